//! The repository's own shape: the library's modules import one another without a circle, and
//! its texts speak of the project, not of how it was made.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir` (recursively) whose name ends in one of `exts`.
fn files(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, exts, out);
        } else if exts.iter().any(|x| p.to_string_lossy().ends_with(x)) {
            out.push(p);
        }
    }
}

/// The top-level module of `src/` a file belongs to (`src/solver/blocks.rs` -> `solver`).
fn module_of(path: &Path) -> String {
    let rel = path.strip_prefix(root().join("src")).expect("under src");
    let first = rel.components().next().expect("a component").as_os_str().to_string_lossy().into_owned();
    first.trim_end_matches(".rs").to_string()
}

/// `crate::NAME` paths in a file's code and docs: the modules it uses.
fn used_modules(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        let name: String = text[i + 7..].chars().take_while(|c| c.is_ascii_lowercase() || *c == '_').collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    out
}

#[test]
fn modules_import_without_a_circle() {
    let mut paths = Vec::new();
    files(&root().join("src"), &[".rs"], &mut paths);
    let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for p in &paths {
        let m = module_of(p);
        if m == "lib" || m == "main" {
            continue;
        }
        let text = std::fs::read_to_string(p).expect("readable");
        let used: Vec<String> = used_modules(&text).into_iter().filter(|u| *u != m).collect();
        uses.entry(m).or_default().extend(used);
    }
    assert!(
        uses.contains_key("solver") && uses["solver"].contains("kinematics"),
        "the scan sees the modules: {uses:?}"
    );
    // Depth-first search for a path back to where it started.
    fn reaches(uses: &BTreeMap<String, BTreeSet<String>>, from: &str, to: &str, seen: &mut BTreeSet<String>) -> bool {
        for next in uses.get(from).into_iter().flatten() {
            if next == to || (seen.insert(next.clone()) && reaches(uses, next, to, seen)) {
                return true;
            }
        }
        false
    }
    for m in uses.keys() {
        assert!(!reaches(&uses, m, m, &mut BTreeSet::new()), "module {m} imports itself through others: {uses:?}");
    }
}

#[test]
fn texts_speak_of_the_project_only() {
    let mut paths = vec![root().join("README.md"), root().join("Cargo.toml"), root().join("package.xml")];
    for dir in ["src", "tests", "config", "msg", "launch"] {
        files(&root().join(dir), &[".rs", ".md", ".sh", ".py", ".yaml", ".msg", ".srv", ".txt", ".xml"], &mut paths);
    }
    let this = root().join(file!().trim_start_matches("./"));
    let words = ["session", "the vm", "design card", "work period", "this stop"];
    let mut read = 0;
    for p in paths.iter().filter(|p| **p != this) {
        let text = std::fs::read_to_string(p).expect("readable").to_lowercase();
        read += 1;
        for w in words {
            assert!(!text.contains(w), "{} speaks of the project's making: '{w}'", p.display());
        }
    }
    assert!(read > 50, "the scan reads the repository's texts ({read})");
}
