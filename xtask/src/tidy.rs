//! Repository checks that run as ordinary tests under `cargo test --workspace`: the names that
//! docs/ARCHITECTURE.md gives the code exist in it, and README.md lists the checks `.ci/run` makes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Names docs/ARCHITECTURE.md writes in backticks that look like Rust but are not this
/// workspace's code, each with what it is.
const NOT_WORKSPACE_CODE: &[(&str, &str)] = &[
    ("auto", "a value of the --compare option"),
    ("synth", "an xtask subcommand"),
    ("exp_m1", "f64::exp_m1, from std"),
];

fn repository_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|error| panic!("{}: {error}", path.display()))
}

/// One package's sources, and the names by which a doc may refer to the package itself.
struct Package {
    /// The folder name, the package name and the package name with `_` for `-`.
    names: BTreeSet<String>,
    /// Every name the sources define: items, modules, fields and enum variants.
    defined: BTreeSet<String>,
}

impl Package {
    fn read(folder: &Path) -> Package {
        let mut names = BTreeSet::new();
        names.insert(folder.file_name().unwrap().to_string_lossy().into_owned());
        let manifest = read(&folder.join("Cargo.toml"));
        if let Some(name) = manifest
            .lines()
            .find_map(|line| line.strip_prefix("name = \""))
            .and_then(|rest| rest.strip_suffix('"'))
        {
            names.insert(name.to_string());
            names.insert(name.replace('-', "_"));
        }
        let mut defined = BTreeSet::new();
        for file in rust_files(&folder.join("src")) {
            let stem = file.file_stem().unwrap().to_string_lossy().into_owned();
            if stem == "mod" {
                let parent = file.parent().unwrap().file_name().unwrap();
                defined.insert(parent.to_string_lossy().into_owned());
            } else {
                defined.insert(stem);
            }
            definitions(&read(&file), &mut defined);
        }
        Package { names, defined }
    }

    fn has(&self, name: &str) -> bool {
        self.names.contains(name) || self.defined.contains(name)
    }
}

/// The `.rs` files under `dir`, recursively.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    files
}

/// Adds the names `source` defines: the name after `fn`, `struct`, `enum`, `trait`, `type`,
/// `const`, `static`, `mod`, `union` or `macro_rules!`, and a field or variant name that starts a
/// line (`name: T,`, `Name,`, `Name(..)`, `Name {`). Comment lines define nothing.
fn definitions(source: &str, defined: &mut BTreeSet<String>) {
    const KEYWORDS: [&str; 10] = [
        "fn",
        "struct",
        "enum",
        "trait",
        "type",
        "const",
        "static",
        "mod",
        "union",
        "macro_rules!",
    ];
    for line in source.lines() {
        let line = line.trim_start();
        if line.starts_with("//") {
            continue;
        }
        let words: Vec<&str> = line
            .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == '!'))
            .filter(|word| !word.is_empty())
            .collect();
        for pair in words.windows(2) {
            if KEYWORDS.contains(&pair[0]) {
                defined.insert(pair[1].trim_end_matches('!').to_string());
            }
        }
        let member = ["pub(crate) ", "pub(super) ", "pub "]
            .iter()
            .find_map(|prefix| line.strip_prefix(prefix))
            .unwrap_or(line);
        let name_end = member
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(member.len());
        let (name, rest) = member.split_at(name_end);
        let is_field = rest.starts_with(':') && !rest.starts_with("::");
        let is_variant = name.starts_with(char::is_uppercase)
            && (rest.is_empty() || [",", "(", " {", " ="].iter().any(|s| rest.starts_with(s)));
        if !name.is_empty() && (is_field || is_variant) {
            defined.insert(name.to_string());
        }
    }
}

/// The inline code spans of a Markdown text, fenced code blocks left out.
fn code_spans(markdown: &str) -> Vec<String> {
    let mut prose = String::new();
    let mut fenced = false;
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced {
            prose.push_str(line);
            prose.push('\n');
        }
    }
    prose
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The span as a Rust path (`Foo`, `Foo::bar`, `crate::Foo`, `foo()`), or `None` for anything
/// else (an option, a file, a command, an expression).
fn rust_path(span: &str) -> Option<Vec<&str>> {
    let path = span.strip_suffix("()").unwrap_or(span);
    let segments: Vec<&str> = path.split("::").collect();
    let identifier = |s: &&str| {
        s.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    segments.iter().all(identifier).then_some(segments)
}

/// Whether every segment of `path` is defined, each in a package that defines the ones before.
fn resolves(path: &[&str], packages: &[Package], dependencies: &BTreeSet<String>) -> bool {
    let path = match path.first() {
        Some(&"crate" | &"self" | &"super") => &path[1..],
        _ => path,
    };
    if path
        .first()
        .is_some_and(|first| dependencies.contains(*first))
    {
        // Another project's crate: nothing here to check it against.
        return true;
    }
    let mut scope: Vec<&Package> = packages.iter().collect();
    for segment in path {
        scope.retain(|package| package.has(segment));
        if scope.is_empty() {
            return false;
        }
    }
    true
}

/// The other projects' crates of the root manifest's `[workspace.dependencies]` (the keys
/// without a `path`).
fn workspace_dependencies(manifest: &str) -> BTreeSet<String> {
    manifest
        .lines()
        .skip_while(|line| line.trim() != "[workspace.dependencies]")
        .skip(1)
        .take_while(|line| !line.starts_with('['))
        .filter(|line| !line.contains("path = "))
        .filter_map(|line| line.split_once('=').map(|(key, _)| key.trim()))
        .filter(|key| !key.is_empty() && !key.starts_with('#'))
        .flat_map(|key| [key.to_string(), key.replace('-', "_")])
        .collect()
}

#[test]
fn every_rust_name_in_the_architecture_doc_exists() {
    let root = repository_root();
    let mut folders: Vec<PathBuf> = std::fs::read_dir(root.join("crates"))
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.join("Cargo.toml").is_file())
        .collect();
    folders.push(root.join("xtask"));
    let packages: Vec<Package> = folders.iter().map(|folder| Package::read(folder)).collect();
    let dependencies = workspace_dependencies(&read(&root.join("Cargo.toml")));
    let doc = read(&root.join("docs/ARCHITECTURE.md"));
    let mut checked = 0;
    let mut missing = BTreeSet::new();
    for span in code_spans(&doc) {
        let Some(path) = rust_path(&span) else {
            continue;
        };
        if NOT_WORKSPACE_CODE.iter().any(|(name, _)| *name == span) {
            continue;
        }
        checked += 1;
        if !resolves(&path, &packages, &dependencies) {
            missing.insert(span);
        }
    }
    assert!(
        missing.is_empty(),
        "docs/ARCHITECTURE.md names {} thing(s) that no package defines (searched the sources \
         under crates/*/src and xtask/src for items, modules, fields and variants; a path's \
         later parts must be defined in the package of its first):\n  {}\nRename them in the \
         doc to what the code calls them, or, for a name that is not this workspace's code, add \
         it with its reason to NOT_WORKSPACE_CODE in xtask/src/tidy.rs.",
        missing.len(),
        missing.into_iter().collect::<Vec<_>>().join("\n  ")
    );
    assert!(
        checked >= 20,
        "only {checked} names checked: is the doc there?"
    );
}

#[test]
fn the_check_finds_a_renamed_name_and_passes_the_real_ones() {
    let mut defined = BTreeSet::new();
    definitions(
        "pub struct Medium<'a> {\n    pub step: f64,\n}\nenum Mode {\n    Auto,\n    Fixed(u8),\n}\n\
         // fn ghost() {}\nimpl Medium<'_> { pub(crate) fn new() {} }\nlet x: u8 = 1;\n",
        &mut defined,
    );
    let expected = ["Auto", "Fixed", "Medium", "Mode", "new", "step"];
    assert_eq!(defined, expected.iter().map(|s| s.to_string()).collect());
    let package = Package {
        names: ["lightpath".to_string()].into(),
        defined,
    };
    let none = BTreeSet::new();
    let packages = [package];
    assert!(resolves(&["lightpath", "Medium"], &packages, &none));
    assert!(resolves(&["Medium", "new"], &packages, &none));
    assert!(!resolves(&["Medium", "ghost"], &packages, &none));
    assert!(!resolves(&["integrator", "Medium"], &packages, &none));
    assert_eq!(rust_path("Foo::bar()"), Some(vec!["Foo", "bar"]));
    assert_eq!(rust_path("--paper"), None);
    assert_eq!(rust_path("crates/scene"), None);
    assert_eq!(rust_path("cargo xtask bench"), None);
    assert_eq!(
        code_spans("a `b` c\n```\n`d`\n```\n`e::f`"),
        ["b".to_string(), "e::f".to_string()]
    );
}

#[test]
fn the_readme_lists_exactly_the_checks_that_ci_runs() {
    let root = repository_root();
    let ci: Vec<String> = read(&root.join(".ci/run"))
        .lines()
        .map(str::trim)
        .filter(|line| line.contains("step cargo"))
        .map(|line| line.replacen("step ", "", 1))
        .collect();
    let readme = read(&root.join("README.md"));
    let development = readme
        .split("\n## ")
        .find(|section| section.starts_with("Development"))
        .expect("README.md has a Development section");
    let listed: Vec<String> = development
        .lines()
        .filter_map(|line| line.strip_prefix("    "))
        .map(str::trim)
        .filter(|line| !line.starts_with("cargo xtask"))
        .map(str::to_string)
        .collect();
    assert_eq!(ci.len(), 4, ".ci/run: {ci:?}");
    assert_eq!(
        listed, ci,
        "README.md's Development section and .ci/run list different checks"
    );
}
