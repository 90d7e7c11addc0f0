//! Every `--help` of the real `ctbench` binary ends with examples (in the style of cli.rs).

use std::path::Path;
use std::process::Output;

mod common;
use common::run;

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn every_help_ends_with_examples_whose_files_exist() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let commands: [&[&str]; 9] = [
        &[],
        &["run"],
        &["validate"],
        &["report"],
        &["bench"],
        &["inspect"],
        &["verify"],
        &["pomdp"],
        &["pomdp", "solve"],
    ];
    let mut files = 0;
    for command in commands {
        let out = run(&[command, &["--help"]].concat());
        assert!(out.status.success(), "{command:?} --help: {}", text(&out));
        let help = String::from_utf8_lossy(&out.stdout).to_string();
        let (_, examples) = help
            .rsplit_once("\nExamples:\n")
            .unwrap_or_else(|| panic!("ctbench {command:?} --help has no Examples section"));
        let lines: Vec<&str> = examples.lines().filter(|l| !l.trim().is_empty()).collect();
        assert!(
            (2..=3).contains(&lines.len()),
            "ctbench {command:?} --help: {} examples, expected 2 or 3 at the end:\n{examples}",
            lines.len()
        );
        for line in &lines {
            let example = line.trim_start();
            assert!(
                example.starts_with("ctbench ") && line.starts_with("  "),
                "ctbench {command:?} --help: the help ends with its examples, not {line:?}"
            );
            if !command.is_empty() {
                let words: Vec<&str> = example.split_whitespace().collect();
                assert_eq!(
                    &words[1..=command.len()],
                    command,
                    "an example of ctbench {command:?} runs another command: {line:?}"
                );
            }
            // The files an example names (experiments, .pomdp files) exist; a glob matches one.
            for word in example.split_whitespace() {
                let is_file = word.ends_with(".yaml") || word.ends_with(".pomdp");
                if !is_file || word.starts_with('/') || word.starts_with("results/") {
                    continue;
                }
                files += 1;
                let path = repo.join(word);
                let (dir, name) = (path.parent().unwrap(), path.file_name().unwrap());
                let found = if word.contains('*') {
                    let suffix = name.to_string_lossy().replace('*', "");
                    std::fs::read_dir(dir).is_ok_and(|mut d| {
                        d.any(|e| e.unwrap().file_name().to_string_lossy().ends_with(&suffix))
                    })
                } else {
                    path.is_file()
                };
                assert!(found, "ctbench {command:?} --help: {word} does not exist");
            }
        }
    }
    assert!(files >= 8, "only {files} example files checked");
}
