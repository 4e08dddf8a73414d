//! The checks on a fixture of each form a cycle takes: each fails naming the cycle, a crate
//! without one passes whatever its tests name, an over-long function is named with its place.

use std::process::Command;

/// Exit code, stdout and stderr of `etic-codecheck args`.
fn codecheck(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_etic-codecheck"))
        .args(args)
        .output()
        .expect("etic-codecheck runs");
    let text = |bytes: &[u8]| String::from_utf8_lossy(bytes).into_owned();
    (out.status.code(), text(&out.stdout), text(&out.stderr))
}

fn fixture(name: &str) -> String {
    format!("{}/tests/fixtures/{name}/src", env!("CARGO_MANIFEST_DIR"))
}

/// The three forms the regular-expression check before this one missed (issue 29), and a path
/// inside a macro call, which syn leaves as tokens.
#[test]
fn a_cycle_through_a_reexport_a_nested_group_a_test_module_or_a_macro_fails_naming_it() {
    for name in ["reexport", "nested_group", "test_helper", "macro_call"] {
        let (code, out, err) = codecheck(&["cycles", &fixture(name)]);
        assert_eq!(code, Some(1), "{name}: {out}{err}");
        assert!(out.contains(": 1 module cycle\n"), "{name}: {out}");
        assert!(out.contains("\n   a -> b -> a\n"), "{name}: {out}");
    }
}

#[test]
fn a_crate_without_a_cycle_passes_whatever_its_tests_name() {
    let (code, out, err) = codecheck(&["cycles", &fixture("clean")]);
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(out.ends_with("clean/src: 0 module cycles\n"), "{out}");
}

#[test]
fn a_function_over_the_length_is_named_with_its_place() {
    let (code, out, err) = codecheck(&["fn-lengths", "--max", "3", &fixture("clean")]);
    assert_eq!(code, Some(1), "{out}{err}");
    assert!(
        out.contains("clean/src/a.rs:3: a::five is 5 lines\n"),
        "{out}"
    );
    // `describe` is 3 lines: at the limit, not over it; the test in `b` is not production.
    assert!(!out.contains("describe is"), "{out}");
    assert!(!out.contains("reaches_anywhere"), "{out}");
    assert!(
        out.contains("1 functions over 3 lines of 2; the longest a::five (5 lines"),
        "{out}"
    );
    let (code, out, _) = codecheck(&["fn-lengths", &fixture("clean")]);
    assert_eq!(code, Some(0), "{out}");
}

#[test]
fn what_is_no_crate_is_refused_with_exit_2_naming_it() {
    let missing = fixture("missing");
    let (code, _, err) = codecheck(&["cycles", &missing]);
    assert_eq!(code, Some(2));
    assert_eq!(
        err,
        format!("etic-codecheck: {missing}: not a directory (expected a crate's src directory)\n")
    );
    let fixtures = format!("{}/tests/fixtures", env!("CARGO_MANIFEST_DIR"));
    let (code, _, err) = codecheck(&["fn-lengths", &fixtures]);
    assert_eq!(code, Some(2));
    assert!(err.contains("holds neither lib.rs nor main.rs"), "{err}");
}

fn pins(other: &str) -> (Option<i32>, String, String) {
    let dir = format!("{}/tests/fixtures/pins", env!("CARGO_MANIFEST_DIR"));
    let main = format!("{dir}/main/manifest.toml");
    codecheck(&["pins", &main, &format!("{dir}/{other}/manifest.toml")])
}

/// Copies that say what the workspace says (features in any order, a table or a string alike)
/// and lock to the same versions pass; path dependencies and crates of its own are not pins.
#[test]
fn pins_copied_as_the_workspace_says_and_locks_pass() {
    let (code, out, err) = pins("agree");
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(
        out.contains("agree/manifest.toml: 3 pins shared with"),
        "{out}"
    );
    assert!(out.contains(", 0 disagreeing\n"), "{out}");
}

#[test]
fn a_pin_that_says_or_locks_otherwise_fails_naming_both() {
    let (code, out, err) = pins("drift");
    assert_eq!(code, Some(1), "{out}{err}");
    assert!(
        out.contains("drift/manifest.toml: [dependencies] clap \"4.5\" without default features with derive, std, where "),
        "{out}"
    );
    assert!(
        out.contains("'s workspace pins \"4.6\" without default features with derive, std\n"),
        "{out}"
    );
    assert!(
        out.contains("drift/Cargo.lock: libc locked at 0.2.180, where "),
        "{out}"
    );
    assert!(out.contains("main/Cargo.lock locks 0.2.191\n"), "{out}");
    assert!(
        out.contains(": 3 pins shared with") && out.contains(", 2 disagreeing\n"),
        "{out}"
    );
    let (code, _, err) = pins("missing");
    assert_eq!(code, Some(2));
    assert!(
        err.starts_with("etic-codecheck: ") && err.contains("missing/manifest.toml: "),
        "{err}"
    );
}
