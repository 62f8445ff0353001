//! `fastslow bias` end to end: the paper's currents become the reference words, bad input fails
//! with one line and a non-zero exit.

use std::process::Command;

fn fastslow(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(args)
        .output()
        .expect("run fastslow");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn paper_currents_give_reference_words() {
    let cases = [
        ("PrBp", "44.16pA", "coarse=1 fine=119 word=0x177D"),
        ("PrSFBp", "1.48pA", "coarse=0 fine=32 word=0x020D"),
        ("OnBn", "762.89nA", "coarse=6 fine=63 word=0x63FF"),
        ("OffBn", "498.62pA", "coarse=2 fine=168 word=0x2A8F"),
        ("RefrBp", "759.37pA", "coarse=3 fine=32 word=0x320D"),
        ("RefrBp", "10.25nA", "coarse=4 fine=54 word=0x436D"),
    ];
    for (bias, current, expect) in cases {
        let (ok, stdout, stderr) = fastslow(&["bias", "word", bias, current]);
        assert!(ok, "{bias} {current}: {stderr}");
        assert!(stdout.starts_with(expect), "{bias} {current}: {stdout}");
    }
}

#[test]
fn libcaer_model_is_selectable() {
    let (ok, stdout, _) = fastslow(&["bias", "word", "PrSFBp", "1.48pA", "--model", "libcaer"]);
    assert!(ok);
    assert!(stdout.starts_with("coarse=0 fine=23 "), "{stdout}");
}

#[test]
fn list_prints_every_bias_of_each_set() {
    for set in ["libcaer", "jaer", "paper-init"] {
        let (ok, stdout, stderr) = fastslow(&["bias", "list", "--set", set]);
        assert!(ok, "{set}: {stderr}");
        assert_eq!(stdout.lines().count(), 1 + 28, "{set}");
    }
    let (_, stdout, _) = fastslow(&["bias", "list", "--set", "paper-init"]);
    let prbp = stdout.lines().find(|l| l.starts_with("PrBp ")).unwrap();
    assert!(
        prbp.contains("0x177D") && prbp.contains("44.15 pA"),
        "{prbp}"
    );
}

#[test]
fn bad_input_is_one_line_and_nonzero() {
    for args in [
        &["bias", "word", "NoSuchBias", "1pA"][..],
        &["bias", "word", "PrBp", "12 parsecs"],
        &["bias", "word", "PrBp", "1A"],
        &["bias", "word", "ApsCas", "1pA"],
        &["bias", "list", "--set", "nope"],
    ] {
        let (ok, stdout, stderr) = fastslow(args);
        assert!(!ok, "{args:?} should fail");
        assert!(stdout.is_empty(), "{args:?}: {stdout}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.starts_with("fastslow: error: "),
            "{args:?}: {stderr}"
        );
        assert!(!stderr.contains("panicked"));
    }
}
