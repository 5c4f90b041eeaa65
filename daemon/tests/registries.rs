//! Every list of domains and methods a user meets follows the registries (`sim::DOMAINS`,
//! `bee::Method::ALL`): `openapi.json`'s enums, the dashboard's start form, `beed collect
//! --help`, and the default task text. A domain or method added to one and missed in another
//! fails here.

use std::collections::BTreeSet;
use std::process::Command;

fn domains() -> BTreeSet<String> {
    sim::DOMAINS.iter().map(|d| d.to_string()).collect()
}

fn methods() -> BTreeSet<String> {
    bee::Method::ALL
        .iter()
        .map(|m| m.as_str().to_string())
        .collect()
}

/// Every `enum` under a property named `field`, anywhere in the document.
fn enums(v: &serde_json::Value, field: &str, out: &mut Vec<BTreeSet<String>>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                if k == field {
                    if let Some(e) = x.get("enum").and_then(|e| e.as_array()) {
                        out.push(e.iter().map(|s| s.as_str().unwrap().to_string()).collect());
                    }
                }
                enums(x, field, out);
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| enums(x, field, out)),
        _ => {}
    }
}

#[test]
fn openapi_enums_are_the_registries() {
    let doc: serde_json::Value = serde_json::from_str(daemon::serve::api::OPENAPI).unwrap();
    for (field, want, at_least) in [("domain", domains(), 2), ("method", methods(), 1)] {
        let mut found = Vec::new();
        enums(&doc, field, &mut found);
        assert!(found.len() >= at_least, "{field}: {found:?}");
        for e in found {
            assert_eq!(e, want, "openapi.json's {field} enum");
        }
    }
}

/// The start form's choices, e.g. `["domain", "Domain", ["blocks", "door", "drawer"]]`.
fn form_choices(js: &str, field: &str) -> BTreeSet<String> {
    let key = format!("[\"{field}\", ");
    let line = js
        .lines()
        .find(|l| l.trim_start().starts_with(&key))
        .unwrap_or_else(|| panic!("app.js has no {field} field"));
    let list = &line[line.find(", [").expect("a choice list") + 3..];
    let list = &list[..list.find(']').unwrap()];
    list.split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect()
}

#[test]
fn dashboard_form_offers_the_registries() {
    let js = include_str!("../assets/app.js");
    assert_eq!(form_choices(js, "domain"), domains());
    assert_eq!(form_choices(js, "method"), methods());
}

#[test]
fn collect_help_names_every_domain_and_method() {
    let out = Command::new(env!("CARGO_BIN_EXE_beed"))
        .args(["collect", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    let line = |flag: &str| {
        let at = help
            .find(flag)
            .unwrap_or_else(|| panic!("no {flag} in {help}"));
        help[at..].lines().take(3).collect::<Vec<_>>().join(" ")
    };
    for d in domains() {
        assert!(line("--domain").contains(&d), "--domain help lacks {d}");
    }
    for m in methods() {
        assert!(line("--method").contains(&m), "--method help lacks {m}");
    }
}

#[test]
fn every_domain_has_its_own_task_text() {
    let cfg = sim::SimConfig::default();
    let texts: BTreeSet<String> = sim::DOMAINS
        .iter()
        .map(|d| sim::default_task(d, &cfg).unwrap())
        .collect();
    assert_eq!(texts.len(), sim::DOMAINS.len(), "{texts:?}");
    assert!(
        texts.iter().all(|t| t.starts_with("explore the")),
        "{texts:?}"
    );
    let e = sim::default_task("kitchen", &cfg).unwrap_err().to_string();
    assert!(
        e.contains("unknown domain 'kitchen'") && e.contains("drawer"),
        "{e}"
    );
}
