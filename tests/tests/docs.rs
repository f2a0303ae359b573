//! The docs say what the code does:
//! - every relative link in README.md, docs/*.md and the crates' README.md files resolves:
//!   the file exists, and an anchor (`path#anchor`, `#anchor`) names a heading of the target
//!   by GitHub's slug;
//! - code cites docs/MDP.md's sections by their names, and docs/MDP.md states the
//!   scenario's platoon sizes as the code draws them;
//! - every `train` command the same files quote (in `sh` code blocks, and the usage lines of
//!   code blocks without a language) names a real subcommand and
//!   only flags that subcommand takes, with each required flag present and each value that
//!   is not a placeholder accepted by its flag's parser (all read from `train::cli`, the
//!   binary's own definition).
//!
//! Markdown is read with pulldown-cmark, command lines split with shlex. Placeholders
//! (`FILE`, `N`), `a|b` alternatives, `[...]` optional groups and `X...` repetitions in a
//! command are its usage notation, not values.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use clap::error::ErrorKind;
use clap::CommandFactory as _;
use pulldown_cmark::{CodeBlockKind, Event, Parser, Tag, TagEnd};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace")
        .to_path_buf()
}

/// README.md, docs/*.md and every other README.md of the workspace (not in hidden or
/// build folders).
fn markdown_files(root: &Path) -> Vec<PathBuf> {
    let mut files = vec![root.join("README.md")];
    let docs = std::fs::read_dir(root.join("docs")).expect("docs/ exists");
    let mut pages: Vec<PathBuf> = docs
        .map(|e| e.expect("docs/ is readable").path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    pages.sort();
    files.extend(pages);
    let mut readmes = Vec::new();
    find_readmes(root, root, &mut readmes);
    readmes.sort();
    files.extend(readmes);
    files
}

fn find_readmes(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
    // Build output, tools' folders and run output; docs/ is read whole above.
    const SKIP_ANYWHERE: [&str; 2] = ["target", "node_modules"];
    const SKIP_AT_ROOT: [&str; 3] = ["docs", "out", "runs"];
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            let skipped = name.starts_with('.')
                || SKIP_ANYWHERE.contains(&name.as_str())
                || (dir == root && SKIP_AT_ROOT.contains(&name.as_str()));
            if !skipped {
                find_readmes(root, &entry.path(), out);
            }
        } else if kind.is_file() && name == "README.md" && dir != root {
            out.push(entry.path());
        }
    }
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// GitHub's anchor for a heading: lowercase, spaces to `-`, every other character but
/// letters, digits, `-` and `_` dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a markdown text's headings, a repeated one with `-1`, `-2`, ... as
/// GitHub numbers them.
fn anchors(markdown: &str) -> BTreeSet<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut anchors = BTreeSet::new();
    for h in headings(markdown) {
        let base = slug(&h);
        let n = seen.entry(base.clone()).or_insert(0);
        anchors.insert(if *n == 0 {
            base.clone()
        } else {
            format!("{base}-{n}")
        });
        *n += 1;
    }
    anchors
}

/// The text of every heading of a markdown text, in order (code spans included).
fn headings(markdown: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut heading: Option<String> = None;
    for event in Parser::new(markdown) {
        match event {
            Event::Start(Tag::Heading { .. }) => heading = Some(String::new()),
            Event::Text(t) | Event::Code(t) => {
                if let Some(h) = heading.as_mut() {
                    h.push_str(&t);
                }
            }
            Event::End(TagEnd::Heading(_)) => out.extend(heading.take()),
            _ => {}
        }
    }
    out
}

/// Link and image targets of a markdown text, with the line each starts on.
fn links(markdown: &str) -> Vec<(usize, String)> {
    Parser::new(markdown)
        .into_offset_iter()
        .filter_map(|(event, range)| match event {
            Event::Start(Tag::Link { dest_url, .. } | Tag::Image { dest_url, .. }) => {
                Some((line_of(markdown, range.start), dest_url.into_string()))
            }
            _ => None,
        })
        .collect()
}

fn line_of(text: &str, offset: usize) -> usize {
    text.get(..offset).map_or(0, |t| t.matches('\n').count()) + 1
}

/// What is wrong with the relative links of `file` (a markdown file under `root`).
fn broken_links(root: &Path, file: &Path) -> Vec<String> {
    let text = read(file);
    let shown = file
        .strip_prefix(root)
        .unwrap_or(file)
        .display()
        .to_string();
    let dir = file.parent().unwrap_or(root);
    let mut problems = Vec::new();
    for (line, dest) in links(&text) {
        // A scheme (https:, mailto:) before any path or anchor: not ours to check.
        if dest
            .split(['/', '#'])
            .next()
            .is_some_and(|head| head.contains(':'))
        {
            continue;
        }
        let (path, anchor) = match dest.split_once('#') {
            Some((path, anchor)) => (path, Some(anchor)),
            None => (dest.as_str(), None),
        };
        let target = if path.is_empty() {
            file.to_path_buf()
        } else if let Some(from_root) = path.strip_prefix('/') {
            root.join(from_root)
        } else {
            dir.join(path)
        };
        if !target.exists() {
            problems.push(format!(
                "{shown}:{line}: link `{dest}`: there is no {}",
                target.strip_prefix(root).unwrap_or(&target).display()
            ));
            continue;
        }
        let Some(anchor) = anchor else { continue };
        if target.extension().is_none_or(|x| x != "md") {
            continue;
        }
        let headings = anchors(&read(&target));
        if !headings.contains(anchor) {
            problems.push(format!(
                "{shown}:{line}: link `{dest}`: {} has no heading with anchor #{anchor}",
                target.strip_prefix(root).unwrap_or(&target).display()
            ));
        }
    }
    problems
}

/// The command lines of a markdown text's code blocks, each block with the line its first
/// line is on: `sh` (or `bash`, `shell`) blocks whole; of a block without a language only
/// the lines that run `train` or `cargo` (usage lines such as `train eval --policy ...`),
/// the others left empty.
fn command_blocks(markdown: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    // (first line, text, whether only command lines count)
    let mut current: Option<(usize, String, bool)> = None;
    for (event, range) in Parser::new(markdown).into_offset_iter() {
        match event {
            Event::Start(Tag::CodeBlock(CodeBlockKind::Fenced(info))) => {
                let lang = info.split_whitespace().next().unwrap_or_default();
                if ["sh", "bash", "shell", ""].contains(&lang) {
                    let first = line_of(markdown, range.start) + 1;
                    current = Some((first, String::new(), lang.is_empty()));
                }
            }
            Event::Text(t) => {
                if let Some((_, text, _)) = current.as_mut() {
                    text.push_str(&t);
                }
            }
            Event::End(TagEnd::CodeBlock) => {
                if let Some((first, text, usage_only)) = current.take() {
                    let text = if usage_only {
                        text.lines()
                            .map(|l| {
                                let program = l.split_whitespace().next().unwrap_or_default();
                                let runs = program == "cargo"
                                    || Path::new(program).file_name().is_some_and(|n| n == "train");
                                if runs {
                                    l
                                } else {
                                    ""
                                }
                            })
                            .collect::<Vec<_>>()
                            .join("\n")
                    } else {
                        text
                    };
                    blocks.push((first, text));
                }
            }
            _ => {}
        }
    }
    blocks
}

/// The `train` invocations of a shell block: (line, subcommand and arguments). A train
/// invocation is `cargo run ... -p train ... -- SUB ...` (also through
/// scripts/cargo-training.sh) or a program named `train` (`./target/release/train`,
/// `train`), after any `VAR=value` assignments.
fn train_commands(first_line: usize, block: &str) -> Result<Vec<(usize, Vec<String>)>, String> {
    let mut commands = Vec::new();
    let mut joined = String::new();
    let mut start = first_line;
    for (line, text) in (first_line..).zip(block.lines()) {
        if joined.is_empty() {
            start = line;
        }
        if let Some(head) = text.strip_suffix('\\') {
            joined.push_str(head);
            joined.push(' ');
            continue;
        }
        joined.push_str(text);
        let words = shlex::split(&joined)
            .ok_or_else(|| format!("line {start}: the shell cannot split `{joined}`"))?;
        joined.clear();
        for simple in words.split(|w| ["|", "||", "&&", ";", "&"].contains(&w.as_str())) {
            let simple = without_redirections(simple);
            let simple: Vec<&str> = simple
                .into_iter()
                .skip_while(|w| {
                    (w.contains('=') && !w.starts_with('-'))
                        || ["nohup", "time", "exec", "env"].contains(w)
                })
                .collect();
            if let Some(args) = train_arguments(&simple) {
                commands.push((start, args.iter().map(|s| s.to_string()).collect()));
            }
        }
    }
    Ok(commands)
}

/// The words of a simple command without its redirections (`> FILE`, `2>&1`, `<FILE`).
fn without_redirections(words: &[String]) -> Vec<&str> {
    let mut kept = Vec::new();
    let mut words = words.iter().map(String::as_str);
    while let Some(word) = words.next() {
        let op = word.trim_start_matches(|c: char| c.is_ascii_digit());
        if op.starts_with(['>', '<']) {
            // A bare operator takes the next word as its target.
            if op.trim_start_matches(['>', '<']).is_empty() {
                words.next();
            }
            continue;
        }
        kept.push(word);
    }
    kept
}

fn train_arguments<'a>(words: &[&'a str]) -> Option<Vec<&'a str>> {
    let program = *words.first()?;
    let cargo_args = match words {
        ["cargo", rest @ ..] => Some(rest),
        ["bash" | "sh", script, rest @ ..] if script.ends_with("cargo-training.sh") => Some(rest),
        _ => None,
    };
    if let Some(args) = cargo_args {
        let (run, rest) = args.split_first()?;
        let dash = rest.iter().position(|w| *w == "--")?;
        let options = rest.get(..dash)?;
        let train = options
            .windows(2)
            .any(|w| matches!(w, ["-p" | "--package", "train"]))
            || options.contains(&"-ptrain")
            || options.contains(&"--package=train");
        return (*run == "run" && train).then(|| rest.get(dash + 1..).unwrap_or_default().to_vec());
    }
    (Path::new(program).file_name()? == "train")
        .then(|| words.get(1..).unwrap_or_default().to_vec())
}

/// A word of usage notation without its optional-group brackets and repetition dots.
fn bare(word: &str) -> &str {
    word.trim_start_matches('[')
        .trim_end_matches(']')
        .trim_end_matches("...")
        .trim_end_matches(']')
}

/// A placeholder (`FILE`, `N`, `M,P`, `FILE.blob`: no lowercase letter before any dot) or
/// a shell expansion (`$f`, `out-$f`).
fn is_placeholder(word: &str) -> bool {
    let head = word.split('.').next().unwrap_or(word);
    word.contains('$') || (!head.is_empty() && !head.chars().any(|c| c.is_lowercase()))
}

/// What is wrong with one quoted `train SUB ...` (its arguments after the program).
fn check_train_command(cli: &clap::Command, args: &[String]) -> Result<(), String> {
    let Some((sub_name, rest)) = args.split_first() else {
        return Err("names no subcommand".into());
    };
    let Some(sub) = cli.find_subcommand(sub_name) else {
        let known: Vec<&str> = cli.get_subcommands().map(|s| s.get_name()).collect();
        return Err(format!(
            "`{sub_name}` is not a train subcommand (there are: {})",
            known.join(", ")
        ));
    };
    let takes = |long: &str| {
        sub.get_arguments().find(|a| {
            a.get_long() == Some(long)
                || a.get_all_aliases()
                    .is_some_and(|aliases| aliases.contains(&long))
        })
    };
    let mut given: BTreeSet<&str> = BTreeSet::new();
    let mut positionals = 0;
    // `[OPTIONS]` is clap's own usage notation for "any of the flags".
    let mut words = rest
        .iter()
        .map(|w| bare(w))
        .filter(|w| !w.is_empty() && *w != "OPTIONS");
    let mut options_end = false;
    while let Some(word) = words.next() {
        if options_end || !word.starts_with('-') || word == "-" {
            positionals += 1;
            continue;
        }
        if word == "--" {
            options_end = true;
            continue;
        }
        if let Some(flag) = word.strip_prefix("--") {
            let (name, inline) = match flag.split_once('=') {
                Some((name, value)) => (name, Some(value)),
                None => (flag, None),
            };
            let Some(arg) = takes(name) else {
                let mut known: Vec<String> = sub
                    .get_arguments()
                    .filter_map(|a| a.get_long().map(|l| format!("--{l}")))
                    .collect();
                known.sort();
                return Err(format!(
                    "`train {sub_name}` has no flag --{name} (it takes {})",
                    known.join(", ")
                ));
            };
            given.insert(arg.get_id().as_str());
            if !arg.get_action().takes_values() {
                if inline.is_some() {
                    return Err(format!("--{name} takes no value"));
                }
                continue;
            }
            let value = match inline {
                Some(value) => value,
                None => match words.next() {
                    Some(value) if !value.starts_with("--") => value,
                    _ => return Err(format!("--{name} is not followed by its value")),
                },
            };
            // Each alternative that is not a placeholder goes through the flag's own parser
            // (clap parses the values before it checks for missing arguments).
            for choice in value.split('|').filter(|c| !is_placeholder(c)) {
                let probe = cli.clone().try_get_matches_from([
                    "train".to_string(),
                    sub_name.clone(),
                    format!("--{name}={choice}"),
                ]);
                if let Err(e) = probe {
                    if matches!(
                        e.kind(),
                        ErrorKind::InvalidValue | ErrorKind::ValueValidation
                    ) {
                        let why = e.to_string();
                        let why = why.lines().next().unwrap_or_default();
                        return Err(format!(
                            "--{name} {choice}: refused ({})",
                            why.trim_start_matches("error: ")
                        ));
                    }
                }
            }
        } else {
            let flag = word.trim_start_matches('-');
            for short in flag.chars() {
                let Some(arg) = sub.get_arguments().find(|a| a.get_short() == Some(short)) else {
                    return Err(format!("`train {sub_name}` has no flag -{short}"));
                };
                given.insert(arg.get_id().as_str());
            }
        }
    }
    // `train eval ...`: the rest left out on purpose, so nothing can be missing.
    if rest.iter().any(|w| w == "...") {
        return Ok(());
    }
    let missing: Vec<String> = sub
        .get_arguments()
        .filter(|a| a.is_required_set() && !a.is_positional())
        .filter(|a| !given.contains(a.get_id().as_str()))
        .filter_map(|a| a.get_long().map(|l| format!("--{l}")))
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "`train {sub_name}` needs {}, which the command leaves out",
            missing.join(", ")
        ));
    }
    let positional_args: Vec<&clap::Arg> = sub.get_positionals().collect();
    let required = positional_args
        .iter()
        .filter(|a| a.is_required_set())
        .count();
    let open_ended = positional_args
        .iter()
        .any(|a| a.get_num_args().is_some_and(|n| n.max_values() > 1));
    if positionals < required || (!open_ended && positionals > positional_args.len()) {
        return Err(format!(
            "`train {sub_name}` takes {} positional argument(s) ({required} required), the \
             command gives {positionals}",
            positional_args.len()
        ));
    }
    Ok(())
}

fn train_cli() -> clap::Command {
    let mut cli = train::cli::Cli::command();
    // Propagates the global flags (--json, --log) and adds --help to every subcommand.
    cli.build();
    cli
}

/// The `train` commands the code blocks of `file` quote, and what is wrong with them.
fn wrong_commands(root: &Path, file: &Path) -> (usize, Vec<String>) {
    let cli = train_cli();
    let shown = file
        .strip_prefix(root)
        .unwrap_or(file)
        .display()
        .to_string();
    let mut problems = Vec::new();
    let mut checked = 0;
    for (first_line, block) in command_blocks(&read(file)) {
        match train_commands(first_line, &block) {
            Err(e) => problems.push(format!("{shown}: {e}")),
            Ok(commands) => {
                for (line, args) in commands {
                    checked += 1;
                    if let Err(e) = check_train_command(&cli, &args) {
                        problems.push(format!("{shown}:{line}: `train {}`: {e}", args.join(" ")));
                    }
                }
            }
        }
    }
    (checked, problems)
}

#[test]
fn every_relative_link_resolves() {
    let root = root();
    let files = markdown_files(&root);
    assert!(
        files.iter().any(|f| f.ends_with("docs/MDP.md"))
            && files.iter().any(|f| f.ends_with("controller/README.md")),
        "the docs were not found: {files:?}"
    );
    let problems: Vec<String> = files.iter().flat_map(|f| broken_links(&root, f)).collect();
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_docs_train_commands_exist_with_their_flags() {
    let root = root();
    // Quoted paths (`--scenario scenarios/eidm.toml`, read while the arguments are parsed)
    // are the repository's, as a reader runs them; the other tests here use absolute paths.
    std::env::set_current_dir(&root).unwrap();
    let mut checked = 0;
    let mut problems = Vec::new();
    for file in markdown_files(&root) {
        let (n, wrong) = wrong_commands(&root, &file);
        checked += n;
        problems.extend(wrong);
    }
    assert!(
        problems.is_empty(),
        "quoted commands the train CLI refuses:\n{}",
        problems.join("\n")
    );
    assert!(
        checked > 0,
        "no train command found in the docs' code blocks"
    );
}

/// The names of a markdown text's headings without their numbers (`## 5. Events` is
/// `Events`).
fn section_names(markdown: &str) -> Vec<String> {
    headings(markdown)
        .iter()
        .map(|h| {
            h.trim()
                .trim_start_matches(|c: char| c.is_ascii_digit())
                .trim_start_matches(". ")
                .to_string()
        })
        .collect()
}

/// Source files that may cite docs/MDP.md: code, scripts, configurations and the model
/// cards.
fn citing_files(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            let skipped = name.starts_with('.')
                || ["target", "node_modules"].contains(&name.as_str())
                || (dir == root && ["docs", "out", "runs"].contains(&name.as_str()));
            if !skipped {
                citing_files(root, &path, out);
            }
        } else if kind.is_file() {
            let ext = path
                .extension()
                .and_then(|x| x.to_str())
                .unwrap_or_default();
            let card = ext == "md" && dir == root.join("models");
            if card || ["rs", "py", "sh", "toml"].contains(&ext) {
                out.push(path);
            }
        }
    }
}

/// Where `text` cites `docs/MDP.md, NAME` with a NAME that is none of `sections`, as
/// (line, what follows the comma). Comment markers are dropped and lines joined first, so
/// a citation may wrap.
fn unknown_sections(text: &str, sections: &[String]) -> Vec<(usize, String)> {
    const CITE: &str = "docs/MDP.md, ";
    let mut joined = String::new();
    let mut line_starts = Vec::new();
    for line in text.lines() {
        line_starts.push(joined.len());
        let line = line.trim_start();
        let line = ["//!", "///", "//", "#"]
            .iter()
            .find_map(|m| line.strip_prefix(m))
            .unwrap_or(line);
        joined.push_str(line.trim());
        joined.push(' ');
    }
    let mut unknown = Vec::new();
    for (at, _) in joined.match_indices(CITE) {
        let rest = joined.get(at + CITE.len()..).unwrap_or_default();
        let named = sections.iter().any(|name| {
            rest.strip_prefix(name.as_str())
                .is_some_and(|after| !after.starts_with(|c: char| c.is_alphanumeric()))
        });
        if !named {
            let line = line_starts.partition_point(|&start| start <= at);
            unknown.push((line, rest.chars().take(40).collect()));
        }
    }
    unknown
}

/// Code cites docs/MDP.md by section name ("docs/MDP.md, Events"); each name is one of
/// its headings, so a renamed section shows every citation to update.
#[test]
fn code_cites_sections_of_mdp_that_exist() {
    let root = root();
    let sections = section_names(&read(&root.join("docs/MDP.md")));
    assert!(
        sections.iter().any(|s| s == "Events"),
        "docs/MDP.md headings: {sections:?}"
    );
    let mut files = Vec::new();
    citing_files(&root, &root, &mut files);
    files.sort();
    // This file quotes the form to test it.
    let this_file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/docs.rs");
    let mut citations = 0;
    let mut problems = Vec::new();
    for file in files.iter().filter(|f| **f != this_file) {
        let Ok(text) = std::fs::read_to_string(file) else {
            continue;
        };
        citations += text.matches("docs/MDP.md, ").count();
        for (line, rest) in unknown_sections(&text, &sections) {
            let shown = file.strip_prefix(&root).unwrap_or(file).display();
            problems.push(format!("{shown}:{line}: docs/MDP.md, {rest}..."));
        }
    }
    assert!(citations > 10, "only {citations} citations found");
    assert!(
        problems.is_empty(),
        "citations of no heading of docs/MDP.md (its headings: {}):\n{}",
        sections.join(", "),
        problems.join("\n")
    );
}

/// docs/MDP.md states the platoon sizes the scenario draws by default, in the code's
/// notation `MIN..=MAX` (today "2..=4").
#[test]
fn mdp_states_the_platoon_sizes_the_scenario_draws() {
    let (min, max) = sim_bridge::scenario::PlatoonInsertion::DEFAULT_SIZE_RANGE;
    let range = format!("{min}..={max}");
    let mdp = read(&root().join("docs/MDP.md"));
    assert!(
        mdp.contains(&range),
        "docs/MDP.md does not give the scenario's initial platoon sizes, {range} \
         (sim_bridge::scenario::PlatoonInsertion::DEFAULT_SIZE_RANGE)"
    );
}

/// The checks themselves, on docs made to be wrong.
mod the_checks {
    use super::*;

    fn page(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn slugs_are_githubs() {
        // Anchors as GitHub renders them for these headings.
        assert_eq!(slug("5. Events"), "5-events");
        assert_eq!(
            slug("What the collision output showed (2026-12-18)"),
            "what-the-collision-output-showed-2026-12-18"
        );
        assert_eq!(
            slug("The car's controller in the loop"),
            "the-cars-controller-in-the-loop"
        );
        assert_eq!(
            slug("`train eval` and snake_case"),
            "train-eval-and-snake_case"
        );
        let repeated = anchors("# Results\n\n## Results\n\n### Results `x`\n");
        assert_eq!(
            repeated,
            ["results", "results-1", "results-x"]
                .map(String::from)
                .into()
        );
    }

    #[test]
    fn a_missing_file_or_heading_is_named() {
        let dir = tempfile::tempdir().unwrap();
        page(
            dir.path(),
            "docs/A.md",
            "# Road and traffic\n\n## 5. Events\n",
        );
        let readme = page(
            dir.path(),
            "README.md",
            "[ok](docs/A.md#5-events) [ok too](#top) [web](https://example.org/x#y)\n\n\
             # Top\n\n[gone](docs/B.md) and\n[no heading](docs/A.md#events)\n\
             ![no figure](docs/figures/none.svg)\n",
        );
        let problems = broken_links(dir.path(), &readme);
        assert_eq!(problems.len(), 3, "{problems:#?}");
        assert!(
            problems[0].starts_with("README.md:5: link `docs/B.md`"),
            "{problems:#?}"
        );
        assert!(
            problems[1].contains("`docs/A.md#events`") && problems[1].contains("#events"),
            "{problems:#?}"
        );
        assert!(problems[2].contains("none.svg"), "{problems:#?}");
    }

    #[test]
    fn a_wrong_subcommand_flag_or_value_is_named() {
        let cli = train_cli();
        let check = |line: &str| {
            let commands = train_commands(1, line).unwrap();
            assert_eq!(commands.len(), 1, "{line}");
            check_train_command(&cli, &commands[0].1)
        };
        // The usage notation of the README passes.
        check("cargo run --release -p train -- eval --policy scripted|random --loads all|M,P[;M,P] --events N [--shield off|veto|substitute] [--out DIR] [--json]").unwrap();
        check("./target/training/release/train export runs/NAME --out models/NAME.blob [--which best|last] [--card]").unwrap();
        check("RUST_LOG=debug ./target/release/train compare EVAL_DIR... [--out DIR]").unwrap();
        check("train replay TRACE --log warn").unwrap();
        check("cargo run --release -p train -- eval ...").unwrap();
        check(
            "train eval --policy scripted --loads all --events N --frame-faults $f --out out/ff-$f",
        )
        .unwrap();
        let wrong = [
            ("train evaluate --policy scripted", "not a train subcommand"),
            (
                "cargo run --release -p train -- eval --policy scripted --loads all --events N --shields veto",
                "no flag --shields",
            ),
            (
                "train eval --policy scripted --loads all --events N --shield off|strict",
                "--shield strict: refused",
            ),
            (
                "train eval --policy scripted --loads all --events ten",
                "--events ten: refused",
            ),
            ("train eval --policy scripted --loads all", "needs --events"),
            (
                "train eval --policy scripted --loads all --events N --out",
                "--out is not followed by its value",
            ),
            ("train plot", "positional"),
            ("train learn --algo ppo EXTRA", "positional"),
        ];
        for (line, expected) in wrong {
            let err = check(line).expect_err(line);
            assert!(err.contains(expected), "{line}: {err}");
        }
        // Other programs and other packages' runs are not train's.
        assert!(train_commands(
            1,
            "bash scripts/run.sh --events 2 # main job\ncargo run -p sim-bridge -- eval"
        )
        .unwrap()
        .is_empty());
    }

    #[test]
    fn a_citation_of_a_section_that_is_not_there_is_found() {
        let sections = section_names("# The task\n\n## 5. Events\n\n## 7. Safety shield\n");
        assert_eq!(sections, ["The task", "Events", "Safety shield"]);
        let code = "/// The judge (docs/MDP.md, Events), the shield (docs/MDP.md, Safety\n\
                    /// shield) and the\n    // reward (docs/MDP.md, Reward).\n\
                    let x = 1; // docs/MDP.md, Eventsful\n";
        let unknown = unknown_sections(code, &sections);
        assert_eq!(unknown.len(), 2, "{unknown:?}");
        assert_eq!(unknown[0].0, 3);
        assert!(unknown[0].1.starts_with("Reward)."), "{unknown:?}");
        assert_eq!(unknown[1].0, 4);
    }

    #[test]
    fn commands_are_read_from_sh_blocks_and_usage_lines_only() {
        let dir = tempfile::tempdir().unwrap();
        let readme = page(
            dir.path(),
            "README.md",
            "```sh\nbash scripts/test.sh\nnohup train plot runs/a > runs/a.log 2>&1 &\n```\n\n\
             ```\ntrain eval --policy scripted --loads all --events N [OPTIONS]\n\
             the paper's tree, not a command\n```\n\n\
             ```toml\n# train learn --algo none\n```\n\n\
             ```\ntrain learn --algo none\n```\n",
        );
        let (checked, problems) = wrong_commands(dir.path(), &readme);
        assert_eq!(checked, 3, "{problems:?}");
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(
            problems[0]
                .starts_with("README.md:16: `train learn --algo none`: --algo none: refused"),
            "{problems:?}"
        );
    }
}
