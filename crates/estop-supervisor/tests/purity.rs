//! The supervisor stays pure, and its modules stay acyclic.
//!
//! * Sources: no `src/` file names a clock (`Instant`, `SystemTime`), threads, sockets, files,
//!   processes, the standard streams, or a printing macro (`print!`, `println!`, `eprint!`,
//!   `eprintln!`, `dbg!`). Comments and string literals do not count. (This crate's
//!   `clippy.toml` refuses the same types, functions and macros where they are used.)
//! * Dependencies: the crate's own are estop-core and small pure crates, and nothing it pulls in
//!   binds to the operating system (`cargo tree`, normal edges).
//! * Modules: the graph of `crate::…` references between the top-level modules, and of the
//!   references between sibling submodules, has no cycle (settings do not import the stop
//!   controllers and back, …).
//!
//! Each check is tested on planted violations first, so that a check that finds nothing is
//! known to be able to find something.
// The test reads the sources and runs cargo: what the crate itself must never do.
#![allow(
    clippy::disallowed_methods,
    clippy::disallowed_types,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

// ---- The source scan -------------------------------------------------------------------------

/// `source` with comments, string and character literals blanked (newlines kept, so lines
/// still count).
fn code_only(source: &str) -> String {
    let chars: Vec<char> = source.chars().collect();
    let at = |k: usize| chars.get(k).copied();
    let blank = |c: char| if c == '\n' { '\n' } else { ' ' };
    let mut out = String::with_capacity(source.len());
    let mut i = 0;
    // Blanks chars[from..to] into `out`.
    let skip = |out: &mut String, from: usize, to: usize| {
        out.extend(chars[from..to.min(chars.len())].iter().map(|&c| blank(c)));
    };
    while i < chars.len() {
        let c = chars[i];
        let end = if c == '/' && at(i + 1) == Some('/') {
            (i..chars.len())
                .find(|&k| chars[k] == '\n')
                .unwrap_or(chars.len())
        } else if c == '/' && at(i + 1) == Some('*') {
            // Block comments nest.
            let (mut depth, mut k) = (0, i);
            while k < chars.len() {
                if chars[k] == '/' && at(k + 1) == Some('*') {
                    depth += 1;
                    k += 2;
                } else if chars[k] == '*' && at(k + 1) == Some('/') {
                    depth -= 1;
                    k += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    k += 1;
                }
            }
            k
        } else if c == 'r' && !ident_char(i.checked_sub(1).and_then(|k| chars.get(k))) {
            // A raw string r"…" or r#"…"#, else an identifier starting with r.
            let hashes = (i + 1..chars.len())
                .take_while(|&k| chars[k] == '#')
                .count();
            if at(i + 1 + hashes) == Some('"') {
                let body = i + 2 + hashes;
                (body..chars.len())
                    .find(|&k| chars[k] == '"' && (1..=hashes).all(|h| at(k + h) == Some('#')))
                    .map_or(chars.len(), |k| k + 1 + hashes)
            } else {
                i
            }
        } else if c == '"' {
            let mut k = i + 1;
            while k < chars.len() && chars[k] != '"' {
                k += if chars[k] == '\\' { 2 } else { 1 };
            }
            k + 1
        } else if c == '\'' && at(i + 1) == Some('\\') {
            (i + 2..chars.len())
                .find(|&k| chars[k] == '\'')
                .map_or(chars.len(), |k| k + 1)
        } else if c == '\'' && at(i + 2) == Some('\'') {
            i + 3
        } else {
            // Code (a lifetime's quote included).
            i
        };
        if end > i {
            skip(&mut out, i, end);
            i = end;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn ident_char(c: Option<&char>) -> bool {
    c.is_some_and(|c| c.is_alphanumeric() || *c == '_')
}

/// A token of code: an identifier (or keyword), `::`, or one punctuation character.
#[derive(Debug, Clone, PartialEq)]
struct Token {
    text: String,
    line: usize,
}

fn tokens(code: &str) -> Vec<Token> {
    let mut out = Vec::new();
    for (n, line) in code.lines().enumerate() {
        let chars: Vec<char> = line.chars().collect();
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            if c.is_alphabetic() || c == '_' {
                let start = i;
                while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                out.push(Token {
                    text: chars[start..i].iter().collect(),
                    line: n + 1,
                });
            } else if c == ':' && chars.get(i + 1) == Some(&':') {
                out.push(Token {
                    text: "::".into(),
                    line: n + 1,
                });
                i += 2;
            } else if c.is_whitespace() || c.is_ascii_digit() {
                i += 1;
            } else {
                out.push(Token {
                    text: c.to_string(),
                    line: n + 1,
                });
                i += 1;
            }
        }
    }
    out
}

/// `std` modules the supervisor must not use at all.
const FORBIDDEN_STD_MODULES: [&str; 4] = ["thread", "net", "fs", "process"];
/// Names that are I/O wherever they come from.
const FORBIDDEN_NAMES: [&str; 6] = [
    "Instant",
    "SystemTime",
    "UNIX_EPOCH",
    "stdin",
    "stdout",
    "stderr",
];
/// Macros that print.
const FORBIDDEN_MACROS: [&str; 5] = ["print", "println", "eprint", "eprintln", "dbg"];

/// Every forbidden use in `source`: (line, what).
fn violations(source: &str) -> Vec<(usize, String)> {
    let toks = tokens(&code_only(source));
    let text = |k: usize| toks.get(k).map_or("", |t| t.text.as_str());
    let mut found = Vec::new();
    for (k, t) in toks.iter().enumerate() {
        let word = t.text.as_str();
        if FORBIDDEN_NAMES.contains(&word) {
            found.push((t.line, word.to_owned()));
        }
        if FORBIDDEN_MACROS.contains(&word) && text(k + 1) == "!" {
            found.push((t.line, format!("{word}!")));
        }
        if word == "std" && text(k + 1) == "::" {
            if FORBIDDEN_STD_MODULES.contains(&text(k + 2)) {
                found.push((t.line, format!("std::{}", text(k + 2))));
            }
            if text(k + 2) == "{" {
                // A grouped import: `use std::{fs, thread::spawn};`.
                let mut depth = 0;
                for u in toks.iter().skip(k + 2) {
                    match u.text.as_str() {
                        "{" => depth += 1,
                        "}" => {
                            depth -= 1;
                            if depth == 0 {
                                break;
                            }
                        }
                        m if depth == 1 && FORBIDDEN_STD_MODULES.contains(&m) => {
                            found.push((u.line, format!("std::{{{m}}}")));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    found
}

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn the_scan_finds_planted_violations() {
    let planted = [
        ("use std::time::Instant;", "Instant"),
        ("let t = std::time::SystemTime::now();", "SystemTime"),
        ("use std::time::{Duration, Instant};", "Instant"),
        ("std::thread::spawn(|| {});", "std::thread"),
        ("use std::{fs, io};", "std::{fs}"),
        (
            "use std::{collections::VecDeque, thread::sleep};",
            "std::{thread}",
        ),
        ("let s = std::net::TcpStream::connect(a);", "std::net"),
        ("std::process::exit(1);", "std::process"),
        ("let _ = std::fs::read(p);", "std::fs"),
        ("println!(\"x\");", "println!"),
        ("print !(\"x\");", "print!"),
        ("eprintln!(\"{e}\");", "eprintln!"),
        ("eprint!(\"x\");", "eprint!"),
        ("let y = dbg!(x);", "dbg!"),
        ("let mut e = std::io::stderr();", "stderr"),
        ("use std::io::{stdout, Write};", "stdout"),
    ];
    for (code, what) in planted {
        let found = violations(code);
        assert!(
            found.iter().any(|(line, w)| *line == 1 && w == what),
            "{code:?}: found {found:?}, expected {what}"
        );
    }
    // Comments, doc comments, strings and look-alike names are not uses.
    let clean = "\
        //! The shell owns std::thread and println!.\n\
        /// Not `Instant::now()`, /* nor std::fs */ never.\n\
        let s = \"println!(\\\"std::net\\\")\";\n\
        let r = r#\"eprintln!(\"Instant\")\"#;\n\
        let instant_speed = v; let prints = 1; let threads = 2;\n\
        use std::time::Duration; use std::io::Write; fn dbg_x() {}\n\
        /* nested /* std::process */ still a comment: SystemTime */\n";
    assert_eq!(violations(clean), vec![]);
    // Line numbers survive comments and strings.
    let lines = "// one\nlet a = \"two\nlines\";\nstd::thread::yield_now();\n";
    assert_eq!(violations(lines), vec![(4, "std::thread".to_owned())]);
}

#[test]
fn the_scan_finds_a_violation_planted_in_a_real_source() {
    let path = crate_dir().join("src/rules.rs");
    let mut source = std::fs::read_to_string(&path).unwrap();
    assert_eq!(violations(&source), vec![], "{}", path.display());
    let n = source.lines().count();
    source.push_str("\nfn planted() { let _ = std::time::Instant::now(); }\n");
    assert_eq!(violations(&source), vec![(n + 2, "Instant".to_owned())]);
}

#[test]
fn no_source_uses_a_clock_threads_sockets_files_processes_or_printing() {
    let files = rust_files(&crate_dir().join("src"));
    assert!(files.len() >= 20, "only {} sources found", files.len());
    let mut all = Vec::new();
    for path in files {
        let source = std::fs::read_to_string(&path).unwrap();
        for (line, what) in violations(&source) {
            all.push(format!("{}:{line}: {what}", path.display()));
        }
    }
    assert!(
        all.is_empty(),
        "the supervisor must stay pure:\n{}",
        all.join("\n")
    );
}

// ---- Dependencies ----------------------------------------------------------------------------

/// The crate's direct dependencies may be only these.
const ALLOWED_DEPENDENCIES: [&str; 5] = ["estop-core", "nalgebra", "thiserror", "serde", "toml"];
/// No crate the supervisor depends on, directly or not, may be one of these (operating-system
/// bindings, sockets, CAN, signals, async runtimes).
const FORBIDDEN_CRATES: [&str; 12] = [
    "libc",
    "nix",
    "rustix",
    "socket2",
    "socketcan",
    "neli",
    "signal-hook",
    "signal-hook-registry",
    "mio",
    "tokio",
    "pyo3",
    "tempfile",
];

/// The crates of `cargo tree` output lines (`name vX.Y.Z …`).
fn crate_names(tree: &str) -> BTreeSet<String> {
    tree.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

/// Dependencies of `manifest`'s `[dependencies]` table.
fn direct_dependencies(manifest: &str) -> BTreeSet<String> {
    let value: toml::Table = toml::from_str(manifest).unwrap();
    value
        .get("dependencies")
        .and_then(|d| d.as_table())
        .map(|t| t.keys().cloned().collect())
        .unwrap_or_default()
}

fn dependency_faults(direct: &BTreeSet<String>, all: &BTreeSet<String>) -> Vec<String> {
    let mut faults: Vec<String> = direct
        .iter()
        .filter(|d| !ALLOWED_DEPENDENCIES.contains(&d.as_str()))
        .map(|d| format!("direct dependency {d} is not on the list"))
        .collect();
    faults.extend(
        all.iter()
            .filter(|c| FORBIDDEN_CRATES.contains(&c.as_str()))
            .map(|c| format!("{c} is pulled in")),
    );
    faults
}

#[test]
fn the_dependency_check_finds_planted_violations() {
    let manifest = "[package]\nname = \"x\"\n[dependencies]\nestop-core.workspace = true\n\
                    socketcan = \"4\"\n[dev-dependencies]\nproptest = \"1\"\n";
    let direct = direct_dependencies(manifest);
    assert_eq!(
        direct,
        BTreeSet::from(["estop-core".into(), "socketcan".into()])
    );
    let tree =
        "estop-supervisor v0.1.0 (/x)\nestop-core v0.1.0 (/y)\nlibc v0.2.1\nsocketcan v4.0.0\n";
    assert_eq!(
        dependency_faults(&direct, &crate_names(tree)),
        vec![
            "direct dependency socketcan is not on the list",
            "libc is pulled in",
            "socketcan is pulled in"
        ]
    );
}

#[test]
fn the_dependencies_are_estop_core_and_small_pure_crates() {
    let manifest = std::fs::read_to_string(crate_dir().join("Cargo.toml")).unwrap();
    let direct = direct_dependencies(&manifest);
    assert!(direct.contains("estop-core"), "{direct:?}");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .current_dir(crate_dir())
        .args([
            "tree",
            "--offline",
            "--locked",
            "-e",
            "normal",
            "-p",
            "estop-supervisor",
            "--prefix",
            "none",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let all = crate_names(&String::from_utf8_lossy(&out.stdout));
    assert!(
        all.contains("estop-core") && all.contains("toml"),
        "{all:?}"
    );
    let faults = dependency_faults(&direct, &all);
    assert!(faults.is_empty(), "{faults:?}");
}

// ---- Module cycles ---------------------------------------------------------------------------

/// The module of a source file: `src/a/b.rs` and `src/a/b/mod.rs` are `a::b`, `src/lib.rs`
/// is the crate root "".
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts.join("::")
}

/// `a::b::c` → `a::b` ("" for a top-level module).
fn parent(module: &str) -> &str {
    module.rsplit_once("::").map_or("", |(p, _)| p)
}

/// The modules a file refers to: `crate::a::b…` → `a::b`, `super::x…` → the parent's `x`
/// (`super::super::…` the grandparent's), each as far as the path names modules of `known`
/// (the longest known prefix).
fn references(module: &str, source: &str, known: &BTreeSet<String>) -> BTreeSet<String> {
    let toks = tokens(&code_only(source));
    let text = |k: usize| toks.get(k).map_or("", |t| t.text.as_str());
    let mut refs = BTreeSet::new();
    let mut k = 0;
    while k < toks.len() {
        let mut base = match text(k) {
            "crate" => String::new(),
            "super" => parent(module).to_owned(),
            _ => {
                k += 1;
                continue;
            }
        };
        let mut j = k + 1;
        while text(j) == "::" && text(j + 1) == "super" {
            base = parent(&base).to_owned();
            j += 2;
        }
        let mut longest = known.contains(&base).then(|| base.clone());
        let mut path = base;
        while text(j) == "::" && ident_char(text(j + 1).chars().next().as_ref()) {
            path = if path.is_empty() {
                text(j + 1).to_owned()
            } else {
                format!("{path}::{}", text(j + 1))
            };
            if known.contains(&path) {
                longest = Some(path.clone());
            }
            j += 2;
        }
        refs.extend(longest.filter(|m| !m.is_empty()));
        k = j.max(k + 1);
    }
    refs
}

/// The edges that must not form cycles: between top-level modules (`a::…` → `b::…`), and
/// between siblings (`p::a` → `p::b`). A module and its own ancestors or descendants are one
/// unit (a parent re-exports its children; a child's tests use the parent).
fn edges(refs: &BTreeMap<String, BTreeSet<String>>) -> BTreeSet<(String, String)> {
    let top = |m: &str| m.split("::").next().unwrap_or("").to_owned();
    let mut out = BTreeSet::new();
    for (from, tos) in refs {
        for to in tos {
            if from.is_empty() || to.is_empty() {
                continue;
            }
            if top(from) != top(to) {
                out.insert((top(from), top(to)));
            } else {
                // Inside one top-level module: the sibling subtrees under the deepest common
                // ancestor.
                let (f, t): (Vec<&str>, Vec<&str>) =
                    (from.split("::").collect(), to.split("::").collect());
                let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
                if common < f.len() && common < t.len() {
                    out.insert((f[..=common].join("::"), t[..=common].join("::")));
                }
            }
        }
    }
    out
}

/// A cycle of `edges`, if there is one (depth-first search with three colours).
fn find_cycle(edges: &BTreeSet<(String, String)>) -> Option<Vec<String>> {
    let mut graph: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (a, b) in edges {
        graph.entry(a).or_default().push(b);
    }
    fn visit<'a>(
        node: &'a str,
        graph: &BTreeMap<&'a str, Vec<&'a str>>,
        finished: &mut BTreeSet<&'a str>,
        path: &mut Vec<&'a str>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|n| *n == node) {
            let mut cycle: Vec<String> = path[i..].iter().map(|s| (*s).to_owned()).collect();
            cycle.push(node.to_owned());
            return Some(cycle);
        }
        if finished.contains(node) {
            return None;
        }
        path.push(node);
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, finished, path) {
                return Some(c);
            }
        }
        path.pop();
        finished.insert(node);
        None
    }
    let mut finished = BTreeSet::new();
    graph
        .keys()
        .find_map(|node| visit(node, &graph, &mut finished, &mut Vec::new()))
}

/// The module graph of the crate's sources (test-only files, `tests.rs`, left out: tests use
/// everything).
fn crate_edges() -> BTreeSet<(String, String)> {
    let src = crate_dir().join("src");
    let files: Vec<PathBuf> = rust_files(&src)
        .into_iter()
        .filter(|f| f.file_name().is_none_or(|n| n != "tests.rs"))
        .collect();
    let known: BTreeSet<String> = files.iter().map(|f| module_of(&src, f)).collect();
    let refs = files
        .iter()
        .map(|f| {
            let module = module_of(&src, f);
            let source = std::fs::read_to_string(f).unwrap();
            let r = references(&module, &source, &known);
            (module, r)
        })
        .collect();
    edges(&refs)
}

#[test]
fn the_cycle_check_finds_planted_cycles() {
    let known: BTreeSet<String> = [
        "settings",
        "stop",
        "stop::tracking",
        "supervisor",
        "supervisor::a",
        "supervisor::b",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    let refs: BTreeMap<String, BTreeSet<String>> = [
        ("settings", "use crate::stop::tracking::ControlSettings;"),
        (
            "stop::tracking",
            "use crate::settings::Settings; use super::ReadyPlan;",
        ),
        (
            "supervisor::a",
            "use super::b::Thing; use crate::settings::Settings;",
        ),
        (
            "supervisor::b",
            "// use super::a::Other;\nfn f() -> super::super::settings::X {}",
        ),
    ]
    .into_iter()
    .map(|(m, s)| (m.to_owned(), references(m, s, &known)))
    .collect();
    assert_eq!(
        refs["stop::tracking"],
        BTreeSet::from(["settings".into(), "stop".into()])
    );
    let e = edges(&refs);
    assert!(e.contains(&("settings".into(), "stop".into())));
    assert!(e.contains(&("supervisor::a".into(), "supervisor::b".into())));
    // A child's reference to its parent is no edge; a comment is no reference; two supers
    // climb two levels.
    assert!(
        !e.contains(&("stop::tracking".into(), "stop".into())),
        "{e:?}"
    );
    assert!(
        !e.contains(&("supervisor::b".into(), "supervisor::a".into())),
        "{e:?}"
    );
    assert!(
        e.contains(&("supervisor".into(), "settings".into())),
        "{e:?}"
    );
    assert_eq!(refs["supervisor::b"], BTreeSet::from(["settings".into()]));
    let cycle = find_cycle(&e).expect("settings → stop → settings");
    assert!(
        cycle.contains(&"settings".to_owned()) && cycle.contains(&"stop".to_owned()),
        "{cycle:?}"
    );
    // Siblings referring to each other are a cycle too.
    let mut e2: BTreeSet<(String, String)> = BTreeSet::new();
    e2.insert(("supervisor::a".into(), "supervisor::b".into()));
    assert_eq!(find_cycle(&e2), None);
    e2.insert(("supervisor::b".into(), "supervisor::a".into()));
    assert!(find_cycle(&e2).is_some());
}

#[test]
fn the_modules_have_no_cycles() {
    let e = crate_edges();
    // The graph is not vacuous: the known one-way dependencies are found.
    for (a, b) in [
        ("stop", "settings"),
        ("supervisor", "stop"),
        ("config", "settings"),
        ("codec", "frame"),
    ] {
        assert!(
            e.contains(&(a.into(), b.into())),
            "{a} → {b} missing from {e:?}"
        );
    }
    assert_eq!(find_cycle(&e), None, "{e:?}");
}
