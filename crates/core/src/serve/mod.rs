//! `soltex serve SCENE`: a live design loop in the browser (issue #18). A small blocking HTTP
//! server (`tiny_http`, one thread per request) serves one page (`page.html`, plain HTML/JS
//! inside the binary) and its API; a file watcher (`watch`) tells the page through
//! server-sent events when the scene or a module it `uses` changed.
//!
//! # Safety
//! It binds 127.0.0.1 unless `--bind` says otherwise (then it warns), and every request must
//! carry the random token of the printed URL (`?token=…`); any other gets 403 and nothing
//! else. The scene runs as under `render`: in the read sandbox, with the budgets of
//! `--max-memory` and `--timeout` (a fresh budget per request). A scene error, a texture
//! fault or a budget passed is an answer to the page (HTTP 422 with the message exactly as the
//! command line prints it), never the server's end.
//!
//! # Latest request wins
//! `/api/render` requests go through one slot: a new one cancels the render in flight
//! ([`Budget::cancel`]; the script and the raster stop at their next time check), waits for it
//! to give back the slot, and the abandoned one answers 409. `pick` and `save` run beside it.
//!
//! # API (every path takes `token`)
//! - `/` the page; `/api/state` JSON: the scene's path, params (name, type, default, value,
//!   prompt, range) and the load error if any;
//! - `/api/render?frame=N&preview=1&aov=depth|normal|texcoord&off=texture,modcoul,transparency,fog&set=NAME%3DVALUE…`
//!   raw 8-bit RGBA, size and timings in `X-` headers;
//! - `/api/save?format=png|exr&…` the frame as a file; `/api/pick?x=&y=&…` `pick`'s line;
//! - `/api/events` server-sent events: `change` after each change of a watched file.

mod job;
mod watch;

use crate::cli::ServeArgs;
use crate::stop::{Stop, note, print};
use job::{JobError, Request};
use soltex_raster::Aov;
use soltex_scene::Budget;
use soltex_script::{ErrorKind, Failure, Options, Program};
use std::collections::HashMap;
use std::io::Write;
use std::net::{IpAddr, SocketAddr, TcpListener};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tiny_http::{Header, Response};

const PAGE: &str = include_str!("page.html");

/// The server's shared state.
struct Server {
    args: ServeArgs,
    token: String,
    /// Requests to `/api/render` so far; the latest one's number wins.
    generation: AtomicU64,
    /// The budget of the render in flight (cancelled by a newer request).
    current: Mutex<Option<Arc<Budget>>>,
    /// Held by the one render running.
    slot: Mutex<()>,
    events: Arc<watch::Events>,
}

/// Runs `soltex serve` until the process is stopped.
pub fn serve(args: &ServeArgs) -> Result<(), Stop> {
    // The scene must exist and be readable (a syntax error is fine: the page shows it).
    if let Err(f) = load(args)
        && f.kind == ErrorKind::Io
    {
        return Err(f.into());
    }
    let ip: IpAddr = args.bind;
    if !ip.is_loopback() {
        note(format_args!(
            "warning: --bind {ip} lets other machines reach this server (the token in its \
             URL is all that keeps them out; the scene's files are readable through it)"
        ));
    }
    let listener = TcpListener::bind(SocketAddr::new(ip, args.port)).map_err(|e| Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: cannot listen on {ip}:{}: {e}", args.port),
    })?;
    let addr = listener.local_addr().map_err(io_failure)?;
    let http = tiny_http::Server::from_listener(listener, None).map_err(|e| Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: cannot start the server: {e}"),
    })?;
    let token = new_token()?;
    let events = Arc::new(watch::Events::default());
    let watcher = watch::start(events.clone());
    let server = Arc::new(Server {
        args: args.clone(),
        token,
        generation: AtomicU64::new(0),
        current: Mutex::new(None),
        slot: Mutex::new(()),
        events,
    });
    server.rewatch(&watcher);
    let host = match addr.ip() {
        IpAddr::V6(v6) => format!("[{v6}]"),
        v4 => v4.to_string(),
    };
    let url = format!("http://{host}:{}/?token={}", addr.port(), server.token);
    print(format_args!("soltex serve: {url}"))?;
    note(format_args!(
        "serving {} (Ctrl-C stops)",
        args.script.scene.display()
    ));
    if args.open {
        open_browser(&url);
    }
    // The watcher's thread re-reads which files to watch after each change.
    {
        let server = server.clone();
        let mut seen = server.events.version();
        std::thread::spawn(move || {
            loop {
                let now = server.events.wait_change(seen);
                seen = now;
                server.rewatch(&watcher);
            }
        });
    }
    for request in http.incoming_requests() {
        let server = server.clone();
        std::thread::spawn(move || server.handle(request));
    }
    Ok(())
}

fn io_failure(e: std::io::Error) -> Failure {
    Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: {e}"),
    }
}

/// 128 random bits, hex.
fn new_token() -> Result<String, Failure> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: no random bytes for the server's token: {e}"),
    })?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// `--open`: hands the URL to the desktop's opener; a failure is only a note.
fn open_browser(url: &str) {
    let opener = if cfg!(target_os = "macos") {
        "open"
    } else {
        "xdg-open"
    };
    if let Err(e) = std::process::Command::new(opener)
        .arg(url)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
    {
        note(format_args!(
            "note: cannot start {opener} ({e}): open the URL yourself"
        ));
    }
}

/// Loads (parses and checks) the scene with the command line's options.
fn load(args: &ServeArgs) -> Result<Program, Failure> {
    let opts: Options = crate::script_options(&args.script)?;
    Program::load(&args.script.scene, &opts)
}

/// Equal in time independent of where two tokens differ.
fn same_token(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

/// The query of a URL as (name, value) pairs, percent-decoded (`+` is a space).
fn query(url: &str) -> (String, Vec<(String, String)>) {
    let (path, q) = url.split_once('?').unwrap_or((url, ""));
    let decode = |s: &str| {
        let s = s.replace('+', " ");
        urlencoding::decode(&s).map(|c| c.into_owned()).unwrap_or(s)
    };
    let pairs = q
        .split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            (decode(k), decode(v))
        })
        .collect();
    (path.to_string(), pairs)
}

fn header(name: &str, value: &str) -> Header {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("ASCII header")
}

fn text(status: u16, body: impl Into<String>) -> Response<std::io::Cursor<Vec<u8>>> {
    Response::from_string(body.into())
        .with_status_code(status)
        .with_header(header("Content-Type", "text/plain; charset=utf-8"))
}

/// A JSON string literal.
fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 || c == '\u{2028}' || c == '\u{2029}' => {
                out.push_str(&format!("\\u{:04x}", c as u32))
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A finite number as JSON (`null` otherwise).
fn json_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".into()
    }
}

impl Server {
    /// Watches the scene and every file it loaded (its `uses` modules), as of now.
    fn rewatch(&self, watcher: &watch::Watcher) {
        let mut files = vec![self.args.script.scene.clone()];
        if let Ok(program) = load(&self.args) {
            for f in program.sources().files() {
                files.push(std::path::PathBuf::from(&f.name));
            }
        }
        watcher.watch(&files);
    }

    fn handle(&self, request: tiny_http::Request) {
        let (path, pairs) = query(request.url());
        let token = pairs
            .iter()
            .find(|(k, _)| k == "token")
            .map(|(_, v)| v.as_str());
        if !token.is_some_and(|t| same_token(t, &self.token)) {
            let _ = request.respond(text(
                403,
                "403 forbidden: this URL needs the server's token\n",
            ));
            return;
        }
        if *request.method() != tiny_http::Method::Get {
            let _ = request.respond(text(405, "only GET\n"));
            return;
        }
        match path.as_str() {
            "/" | "/index.html" => {
                let _ = request.respond(
                    Response::from_string(PAGE)
                        .with_header(header("Content-Type", "text/html; charset=utf-8"))
                        .with_header(header("Cache-Control", "no-store")),
                );
            }
            "/api/state" => {
                let _ = request.respond(
                    Response::from_string(self.state(&pairs))
                        .with_header(header("Content-Type", "application/json")),
                );
            }
            "/api/events" => self.events(request),
            "/api/render" => {
                let response = self.render(&pairs);
                let _ = request.respond(response);
            }
            "/api/pick" => {
                let response = self.pick(&pairs);
                let _ = request.respond(response);
            }
            "/api/save" => {
                let response = self.save(&pairs);
                let _ = request.respond(response);
            }
            _ => {
                let _ = request.respond(text(404, "404 not found\n"));
            }
        }
    }

    /// `/api/state`: the scene's params (with the command line's `--set` values) or its error.
    fn state(&self, _pairs: &[(String, String)]) -> String {
        let scene = json_str(&self.args.script.scene.display().to_string());
        let version = self.events.version();
        let sets: HashMap<String, String> = self
            .args
            .script
            .sets
            .iter()
            .filter_map(|s| s.split_once('='))
            .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
            .collect();
        match load(&self.args) {
            Err(f) => format!(
                "{{\"scene\":{scene},\"version\":{version},\"params\":null,\"error\":{}}}",
                json_str(f.rendered.trim_end())
            ),
            Ok(program) => {
                let params: Vec<String> = program
                    .params()
                    .iter()
                    .map(|p| {
                        let value = sets
                            .get(&p.name.to_ascii_lowercase())
                            .cloned()
                            .unwrap_or_else(|| p.default.clone());
                        let range = match p.range {
                            Some((lo, hi)) => format!("[{},{}]", json_num(lo), json_num(hi)),
                            None => "null".into(),
                        };
                        format!(
                            "{{\"name\":{},\"type\":{},\"default\":{},\"value\":{},\"prompt\":{},\"range\":{range}}}",
                            json_str(&p.name),
                            json_str(&p.ty),
                            json_str(&p.default),
                            json_str(&value),
                            json_str(&p.prompt)
                        )
                    })
                    .collect();
                format!(
                    "{{\"scene\":{scene},\"version\":{version},\"params\":[{}],\"error\":null}}",
                    params.join(",")
                )
            }
        }
    }

    /// The page's request from a query.
    fn request(pairs: &[(String, String)]) -> Request {
        let mut req = Request {
            frame: 1,
            ..Request::default()
        };
        for (k, v) in pairs {
            match k.as_str() {
                "set" => req.sets.push(v.clone()),
                "frame" => req.frame = v.parse().unwrap_or(1),
                "preview" => req.preview = v == "1",
                "aov" => {
                    req.aov = match v.as_str() {
                        "depth" => Some(Aov::Depth),
                        "normal" => Some(Aov::Normal),
                        "texcoord" => Some(Aov::TexCoord),
                        _ => None,
                    }
                }
                "off" => {
                    for pass in v.split(',') {
                        match pass {
                            "texture" => req.no_texture = true,
                            "modcoul" => req.no_modcoul = true,
                            "transparency" => req.no_transparency = true,
                            "fog" => req.no_fog = true,
                            _ => {}
                        }
                    }
                }
                _ => {}
            }
        }
        req
    }

    /// A failed job as the page's answer: 422 with the message, or 409 when superseded.
    fn failed(e: JobError) -> Response<std::io::Cursor<Vec<u8>>> {
        match e {
            JobError::Cancelled => text(409, "superseded by a newer request\n"),
            JobError::Failed(f) => text(422, f.rendered.trim_end().to_string()),
        }
    }

    /// `/api/render`, latest request wins (module doc).
    fn render(&self, pairs: &[(String, String)]) -> Response<std::io::Cursor<Vec<u8>>> {
        let t0 = Instant::now();
        let req = Server::request(pairs);
        let mine = self.generation.fetch_add(1, Ordering::SeqCst) + 1;
        if let Some(b) = self
            .current
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            b.cancel();
        }
        let _slot = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        let budget = job::new_budget(&self.args.script);
        {
            // Checked and published under one lock: a newer request either is seen here or
            // finds this budget to cancel.
            let mut current = self.current.lock().unwrap_or_else(|e| e.into_inner());
            if self.generation.load(Ordering::SeqCst) != mine {
                return Server::failed(JobError::Cancelled);
            }
            *current = Some(budget.clone());
        }
        let waited = t0.elapsed();
        let result = job::picture(&self.args.script, &req, &budget);
        let _ = self
            .current
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take_if(|b| Arc::ptr_eq(b, &budget));
        match result {
            Err(e) => Server::failed(e),
            Ok(p) => {
                let log: String = p.log.join("\n").chars().take(4000).collect();
                Response::from_data(p.rgba)
                    .with_header(header("Content-Type", "application/octet-stream"))
                    .with_header(header("X-Width", &p.width.to_string()))
                    .with_header(header("X-Height", &p.height.to_string()))
                    .with_header(header("X-Frames", &p.frames.to_string()))
                    .with_header(header(
                        "X-Render-Ms",
                        &format!("{:.1}", (t0.elapsed() - waited).as_secs_f64() * 1e3),
                    ))
                    .with_header(header("X-Log", &urlencoding::encode(&log)))
            }
        }
    }

    fn pick(&self, pairs: &[(String, String)]) -> Response<std::io::Cursor<Vec<u8>>> {
        let req = Server::request(pairs);
        let get = |name: &str| {
            pairs
                .iter()
                .find(|(k, _)| k == name)
                .and_then(|(_, v)| v.parse::<u32>().ok())
        };
        let (Some(x), Some(y)) = (get("x"), get("y")) else {
            return text(400, "pick needs x and y\n");
        };
        let budget = job::new_budget(&self.args.script);
        match job::pick(&self.args.script, &req, x, y, &budget) {
            Ok(line) => text(200, line),
            Err(e) => Server::failed(e),
        }
    }

    fn save(&self, pairs: &[(String, String)]) -> Response<std::io::Cursor<Vec<u8>>> {
        let req = Server::request(pairs);
        let exr = pairs.iter().any(|(k, v)| k == "format" && v == "exr");
        let budget = job::new_budget(&self.args.script);
        match job::file(&self.args.script, &req, exr, &budget) {
            Err(e) => Server::failed(e),
            Ok(bytes) => {
                let stem = self
                    .args
                    .script
                    .scene
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "frame".into());
                let stem: String = stem
                    .chars()
                    .map(|c| {
                        if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                            c
                        } else {
                            '_'
                        }
                    })
                    .collect();
                let ext = if exr { "exr" } else { "png" };
                let mime = if exr { "image/x-exr" } else { "image/png" };
                Response::from_data(bytes)
                    .with_header(header("Content-Type", mime))
                    .with_header(header(
                        "Content-Disposition",
                        &format!("attachment; filename=\"{stem}.{ext}\""),
                    ))
            }
        }
    }

    /// `/api/events`: an event stream written straight to the connection (tiny_http's own
    /// responses are buffered), one `change` event per change, a comment every 15 s.
    fn events(&self, request: tiny_http::Request) {
        let mut out = request.into_writer();
        let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n: soltex serve\n\n";
        if out
            .write_all(head.as_bytes())
            .and_then(|()| out.flush())
            .is_err()
        {
            return;
        }
        let mut seen = self.events.version();
        loop {
            let now = self
                .events
                .wait_change_timeout(seen, std::time::Duration::from_secs(15));
            let msg = if now == seen {
                ": keep-alive\n\n".to_string()
            } else {
                seen = now;
                format!("event: change\ndata: {now}\n\n")
            };
            if out
                .write_all(msg.as_bytes())
                .and_then(|()| out.flush())
                .is_err()
            {
                return;
            }
        }
    }
}
