//! Parses the files named on the command line and prints their diagnostics (a debugging aid;
//! the real front end is `soltex check`). Knows nothing about checking beyond syntax.

fn main() {
    let mut map = soltex_syntax::SourceMap::new();
    let mut status = 0;
    for path in std::env::args().skip(1) {
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{path}: {e}");
                status = 2;
                continue;
            }
        };
        let id = map.add(path.clone(), text);
        let (_, diags) = soltex_syntax::parse(id, &map.get(id).text);
        for d in &diags {
            eprint!("{}", soltex_syntax::diag::render(&map, d, false));
        }
        if !diags.is_empty() {
            status = 1;
        }
    }
    std::process::exit(status);
}
