//! `soltex serve` (issue #18) from the outside: the real binary started on a free port, its
//! HTTP API asked over a plain TCP connection (HTTP/1.0, so no chunking to undo), and the page
//! driven in headless Chromium by `tests/serve/browser.py` (selenium, from the venv that
//! `.ci/run` makes). Every server started here is killed by its PID when its test ends, and
//! every wait is bounded.

mod util;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;
use util::Dir;

/// A small scene: a sphere whose hue is a param with a range.
const SCENE: &str = "
param hue: real := 150 'hue of the ball' range 0..360;
param big: boolean := false 'a larger ball';
var f: fig;
begin
  resolution(64, 48);
  if big then f := sphere(60, 24, 16) else f := sphere(40, 24, 16);
  putcolor(f, hue, 0.5, 0.8);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  diffuse(<<0.2, 0.2, 0.2>>);
  bckcolor(0, 0.75, 1);
  draw f;
  image;
end.
";

/// A running `soltex serve`, killed by PID when dropped.
struct Serve {
    child: Child,
    /// `127.0.0.1:PORT`.
    addr: String,
    token: String,
    stderr: mpsc::Receiver<String>,
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Serve {
    /// Starts `soltex serve ARGS --port 0` in `dir` and reads the URL it prints.
    fn start(dir: &Dir, args: &[&str]) -> Serve {
        let mut child = Command::new(env!("CARGO_BIN_EXE_soltex"))
            .current_dir(&dir.path)
            .arg("serve")
            .args(args)
            .args(["--port", "0"])
            .env("NO_COLOR", "1")
            .env_remove("SOLTEX_SHADERS")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start soltex serve");
        let stdout = child.stdout.take().expect("stdout");
        let stderr = child.stderr.take().expect("stderr");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        let (etx, erx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = etx.send(line);
            }
        });
        let line = rx.recv_timeout(Duration::from_secs(60));
        let mut serve = Serve {
            child,
            addr: String::new(),
            token: String::new(),
            stderr: erx,
        };
        let line = line.unwrap_or_else(|_| panic!("no URL printed: {}", serve.stderr_text()));
        let url = line
            .trim()
            .strip_prefix("soltex serve: http://")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
        let (addr, rest) = url.split_once('/').expect("a path");
        serve.addr = addr.to_string();
        serve.token = rest.strip_prefix("?token=").expect("a token").to_string();
        assert_eq!(serve.token.len(), 32, "{}", serve.token);
        serve
    }

    fn url(&self) -> String {
        format!("http://{}/?token={}", self.addr, self.token)
    }

    fn stderr_text(&self) -> String {
        let mut out = Vec::new();
        while let Ok(l) = self.stderr.recv_timeout(Duration::from_millis(200)) {
            out.push(l);
        }
        out.join("\n")
    }

    /// `GET path` (with the token appended when `with_token`).
    fn get(&self, path: &str, with_token: bool) -> Reply {
        let path = if with_token {
            let sep = if path.contains('?') { '&' } else { '?' };
            format!("{path}{sep}token={}", self.token)
        } else {
            path.to_string()
        };
        get(&self.addr, &path)
    }

    fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

/// One HTTP/1.0 GET (the connection closes after the reply), bounded by a 120 s timeout.
fn get(addr: &str, path: &str) -> Reply {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).expect("read the reply");
    let end = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("a header block");
    let head = String::from_utf8_lossy(&raw[..end]).into_owned();
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|c| c.parse().ok())
        .expect("a status");
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Reply {
        status,
        headers,
        body: raw[end + 4..].to_vec(),
    }
}

#[test]
fn every_request_without_the_token_is_refused() {
    let d = Dir::new("serve-token");
    d.write("s.stx", SCENE);
    let s = Serve::start(&d, &["s.stx"]);
    for path in [
        "/",
        "/api/state",
        "/api/render",
        "/api/events",
        "/api/save",
        "/nope",
    ] {
        assert_eq!(s.get(path, false).status, 403, "{path}");
        let wrong = format!("{path}?token={}", "0".repeat(32));
        assert_eq!(
            s.get(&wrong, false).status,
            403,
            "{path} with a wrong token"
        );
    }
    let page = s.get("/", true);
    assert_eq!(page.status, 200);
    assert!(
        page.text().contains("<canvas id=\"frame\""),
        "{}",
        page.text()
    );
    assert_eq!(s.get("/nope", true).status, 404);
}

#[test]
fn the_state_lists_the_params_with_their_ranges_and_the_set_values() {
    let d = Dir::new("serve-state");
    d.write("s.stx", SCENE);
    let s = Serve::start(&d, &["s.stx", "--set", "big=true"]);
    let state = s.get("/api/state", true).text();
    assert!(
        state.contains(r#"{"name":"hue","type":"real","default":"150","value":"150","prompt":"hue of the ball","range":[0,360]}"#),
        "{state}"
    );
    assert!(
        state.contains(r#"{"name":"big","type":"boolean","default":"false","value":"true","prompt":"a larger ball","range":null}"#),
        "{state}"
    );
}

fn render_scene(s: &Serve, query: &str) -> Reply {
    s.get(&format!("/api/render?{query}"), true)
}

#[test]
fn renders_follow_the_sets_and_errors_read_as_check_prints_them() {
    let d = Dir::new("serve-render");
    let scene = d.write("s.stx", SCENE);
    let mut s = Serve::start(&d, &["s.stx"]);
    let a = render_scene(&s, "");
    assert_eq!(a.status, 200, "{}", a.text());
    assert_eq!(
        (a.header("X-Width"), a.header("X-Height")),
        (Some("64"), Some("48"))
    );
    assert_eq!(a.body.len(), 64 * 48 * 4);
    let b = render_scene(&s, "set=hue%3D20");
    assert_eq!(b.status, 200);
    assert_ne!(a.body, b.body, "--set hue=20 changed nothing");
    let preview = render_scene(&s, "set=hue%3D20&preview=1");
    assert_eq!(preview.header("X-Width"), Some("32"));
    let normal = render_scene(&s, "aov=normal");
    assert_ne!(normal.body, a.body);
    // The same as `soltex render --set hue=20`, pixel for pixel (PNG from save).
    let png = s.get("/api/save?format=png&set=hue%3D20", true);
    assert_eq!(png.status, 200);
    d.soltex(&["render", "s.stx", "-o", "cli.png", "--set", "hue=20", "-q"])
        .ok();
    let cli = image::open(d.join("cli.png")).unwrap().to_rgba8();
    let served = image::load_from_memory(&png.body).unwrap().to_rgba8();
    assert_eq!(cli.as_raw(), served.as_raw());
    // Broken: the message is what `soltex check` prints, and the server stays up.
    std::fs::write(&scene, SCENE.replace("draw f;", "draw f +;")).unwrap();
    let bad = render_scene(&s, "");
    assert_eq!(bad.status, 422);
    let check = d.soltex(&["check", "s.stx"]).fails_with(2);
    assert_eq!(bad.text(), check.stderr.trim_end());
    assert!(bad.text().contains("s.stx:"), "{}", bad.text());
    // A render error (a bad --set) is also an answer, not the end.
    let bad_set = render_scene(&s, "set=nosuch%3D1");
    assert_eq!(bad_set.status, 422);
    std::fs::write(&scene, SCENE).unwrap();
    assert_eq!(render_scene(&s, "").body, a.body);
    let pick = s.get("/api/pick?x=32&y=24", true);
    assert!(
        pick.text().starts_with("pixel (32, 24): figure 1"),
        "{}",
        pick.text()
    );
    assert!(s.alive());
}

/// A bump-textured ball in two frames (the second one turned), for passes, frames and saving.
const TEXTURED: &str = "
uses 'chapter5.stx';
function bump(x, y, z: real): real;
begin
  bump := stripes(x, y, z, 4, 20, 0, 2, 1);
end;
var f: fig; xmin, xmax, ymin, ymax, zmin, zmax: vector;
begin
  resolution(64, 48);
  f := sphere(40, 24, 16);
  putcolor(f, 150, 0.5, 0.8);
  extrema(f, xmin, xmax, ymin, ymax, zmin, zmax);
  init_text(f, projx(xmin), projx(xmax), projy(ymin), projy(ymax), projz(zmin), projz(zmax));
  settexture(TEXTURE);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  diffuse(<<0.2, 0.2, 0.2>>);
  draw f;
  image;
  rotate(f, <<0, 0, 0>>, 30, <<0, 1, 0>>);
  draw f;
  image;
end.
";

#[test]
fn passes_frames_and_saved_files() {
    let d = Dir::new("serve-passes");
    d.write("t.stx", &TEXTURED.replace("TEXTURE", "true"));
    d.write("plain.stx", &TEXTURED.replace("TEXTURE", "false"));
    let s = Serve::start(&d, &["t.stx"]);
    let textured = render_scene(&s, "");
    assert_eq!(textured.status, 200, "{}", textured.text());
    assert_eq!(textured.header("X-Frames"), Some("2"));
    let off = render_scene(&s, "off=texture");
    assert_ne!(
        off.body, textured.body,
        "switching the texture off changed nothing"
    );
    let plain = Serve::start(&d, &["plain.stx"]);
    assert_eq!(render_scene(&plain, "").body, off.body);
    // Switching off a pass the scene does not use changes nothing.
    assert_eq!(
        render_scene(&s, "off=fog,transparency,modcoul").body,
        textured.body
    );
    let second = render_scene(&s, "frame=2");
    assert_eq!(second.status, 200);
    assert_ne!(second.body, textured.body);
    let third = render_scene(&s, "frame=3");
    assert_eq!(third.status, 422);
    assert_eq!(
        third.text(),
        "error: frame 3 does not exist: the scene makes 2 frames"
    );
    let exr = s.get("/api/save?format=exr&aov=depth&frame=2", true);
    assert_eq!(exr.status, 200, "{}", exr.text());
    assert_eq!(&exr.body[..4], &[0x76, 0x2f, 0x31, 0x01], "not OpenEXR");
    assert_eq!(
        exr.header("Content-Disposition"),
        Some("attachment; filename=\"t.exr\"")
    );
}

#[test]
fn a_newer_render_abandons_the_one_in_flight() {
    let d = Dir::new("serve-latest");
    d.write(
        "s.stx",
        &SCENE
            .replace(
                "param big",
                "param slow: boolean := false 'loop for ever';\nparam big",
            )
            .replace("var f: fig;", "var f: fig; i: integer;")
            .replace("begin\n", "begin\n  while slow do i := 0;\n"),
    );
    let s = Serve::start(&d, &["s.stx"]);
    let (addr, token) = (s.addr.clone(), s.token.clone());
    let first = std::thread::spawn(move || {
        get(&addr, &format!("/api/render?set=slow%3Dtrue&token={token}"))
    });
    // The first request is looping in the script once the second arrives; it is cancelled
    // (409), however long the second waits for the slot.
    std::thread::sleep(Duration::from_millis(500));
    let second = render_scene(&s, "set=slow%3Dfalse");
    assert_eq!(second.status, 200, "{}", second.text());
    let first = first.join().unwrap();
    assert_eq!(first.status, 409, "{}", first.text());
}

#[test]
fn an_edit_of_a_used_module_is_announced_to_the_page() {
    let d = Dir::new("serve-watch");
    d.write("colour.stx", "const BALLHUE = 150;\n");
    let scene = SCENE.replace(
        "param hue: real := 150",
        "uses 'colour.stx';\nparam hue: real := BALLHUE",
    );
    d.write("s.stx", &scene);
    let s = Serve::start(&d, &["s.stx"]);
    let mut events = TcpStream::connect(&s.addr).unwrap();
    events
        .set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    write!(
        events,
        "GET /api/events?token={} HTTP/1.0\r\nHost: x\r\n\r\n",
        s.token
    )
    .unwrap();
    let mut reader = BufReader::new(events);
    let mut line = String::new();
    reader.read_line(&mut line).unwrap();
    assert!(line.starts_with("HTTP/1.1 200"), "{line}");
    // The stream is open: the first comment arrived.
    loop {
        line.clear();
        assert!(reader.read_line(&mut line).unwrap() > 0, "the stream ended");
        if line.starts_with(": soltex serve") {
            break;
        }
    }
    d.write("colour.stx", "const BALLHUE = 30;\n");
    let mut got = String::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        assert!(
            std::time::Instant::now() < deadline,
            "no change event in 60 s: {got}"
        );
        line.clear();
        let n = reader.read_line(&mut line).expect("an event within 60 s");
        assert!(n > 0, "the stream ended: {got}");
        got.push_str(&line);
        if line.starts_with("event: change") {
            break;
        }
    }
    let state = s.get("/api/state", true).text();
    assert!(state.contains(r#""default":"30""#), "{state}");
}

#[test]
fn listening_beyond_loopback_warns() {
    let d = Dir::new("serve-bind");
    d.write("s.stx", SCENE);
    let s = Serve::start(&d, &["s.stx", "--bind", "0.0.0.0"]);
    let err = s.stderr_text();
    assert!(
        err.contains("warning: --bind 0.0.0.0 lets other machines"),
        "{err}"
    );
    let d2 = Dir::new("serve-missing");
    let r = d2
        .soltex(&["serve", "nope.stx", "--port", "0"])
        .fails_with(1);
    assert!(r.stderr.contains("cannot read nope.stx"), "{}", r.stderr);
}

#[test]
fn a_param_range_is_checked() {
    let d = Dir::new("serve-range");
    d.write(
        "r.stx",
        "param a: real := 1 'amp' range 0..3;\nparam c: boolean := true 'flag' range 0..1;\n\
         param e: integer := 1 range 2..1;\nparam f: real := 1 range 0..a;\nbegin end.\n",
    );
    let r = d.soltex(&["check", "r.stx"]).fails_with(2);
    assert!(
        r.stderr.contains(
            "r.stx:2:39: error: only a real or integer param has a range, not a boolean one"
        ),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr
            .contains("r.stx:3:29: error: this range is empty: 2 is not below 1"),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr
            .contains("r.stx:4:29: error: this must be a constant expression"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("r.stx:1:"), "{}", r.stderr);
    // `range` is a name everywhere else.
    d.write(
        "n.stx",
        "var range: integer;\nbegin range := 2; writeln(range); image end.\n",
    );
    assert_eq!(
        d.soltex(&["check", "n.stx"]).ok().stderr,
        "2\nn.stx: ok (1 image)\n"
    );
}

/// The Python that has selenium (the venv `.ci/run` makes), if any.
fn browser_python() -> Option<PathBuf> {
    let venv = util::root().join("target/serve-venv/bin/python");
    let python = std::env::var_os("SOLTEX_BROWSER_PYTHON").map_or(venv, PathBuf::from);
    let tools = [
        python.as_path(),
        Path::new("/usr/bin/chromium"),
        Path::new("/usr/bin/chromedriver"),
    ];
    if tools.iter().all(|p| p.exists()) {
        Some(python)
    } else if std::env::var_os("SOLTEX_REQUIRE_BROWSER").is_some() {
        panic!("SOLTEX_REQUIRE_BROWSER is set but one of {tools:?} is missing");
    } else {
        eprintln!("skipped: no headless Chromium with selenium (see .ci/run): {tools:?}");
        None
    }
}

/// The page in headless Chromium on photo 20 (a copy, which the browser script edits).
/// `SOLTEX_SERVE_SCREENSHOT=docs/serve.png` also keeps the screenshot there.
#[test]
fn the_page_in_a_browser() {
    let Some(python) = browser_python() else {
        return;
    };
    let d = Dir::new("serve-browser");
    let scene = d.write(
        "photo20.stx",
        &std::fs::read_to_string(util::repo("scenes/photos/photo20.stx")).unwrap(),
    );
    let s = Serve::start(&d, &["photo20.stx"]);
    let (report, shot) = (d.join("report.json"), d.join("page.png"));
    let out = Command::new("timeout")
        .args(["-k", "10", "600"])
        .arg(&python)
        .arg(util::repo("tests/serve/browser.py"))
        .arg(s.url())
        .arg(&scene)
        .arg(&report)
        .arg(&shot)
        .output()
        .expect("run the browser script");
    assert!(
        out.status.success(),
        "browser.py failed\nstdout:\n{}\nstderr:\n{}\nserver:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
        s.stderr_text()
    );
    let text = std::fs::read_to_string(&report).unwrap();
    eprintln!("browser report: {text}");
    let field = |name: &str| -> String {
        let key = format!("\"{name}\": ");
        let at = text
            .find(&key)
            .unwrap_or_else(|| panic!("{name} in {text}"))
            + key.len();
        let rest = &text[at..];
        if let Some(body) = rest.strip_prefix('"') {
            let mut out = String::new();
            let mut chars = body.chars();
            while let Some(c) = chars.next() {
                match c {
                    '"' => break,
                    '\\' => match chars.next() {
                        Some('n') => out.push('\n'),
                        Some('t') => out.push('\t'),
                        Some('u') => {
                            let hex: String = chars.by_ref().take(4).collect();
                            out.push(
                                char::from_u32(u32::from_str_radix(&hex, 16).unwrap()).unwrap(),
                            );
                        }
                        Some(c) => out.push(c),
                        None => break,
                    },
                    c => out.push(c),
                }
            }
            out
        } else {
            rest.split([',', '\n']).next().unwrap().to_string()
        }
    };
    assert_eq!(field("no_token_status"), "403");
    assert!(field("pick").starts_with("pixel ("), "{text}");
    assert!(field("command").contains("--set Fact=1.2"), "{text}");
    // The page's error is what `soltex check` prints for the broken scene.
    std::fs::write(&scene, field("broken_text")).unwrap();
    let check = d.soltex(&["check", "photo20.stx"]).fails_with(2);
    assert_eq!(field("diag"), check.stderr.trim_end());
    assert!(field("diag").starts_with("photo20.stx:"), "{text}");
    if let Some(keep) = std::env::var_os("SOLTEX_SERVE_SCREENSHOT") {
        std::fs::copy(&shot, util::root().join(keep)).unwrap();
    }
}
