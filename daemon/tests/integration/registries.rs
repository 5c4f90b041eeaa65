//! Every list of domains and methods a user meets follows the registries (`sim::DOMAINS`,
//! `bee::Method::ALL`): the served OpenAPI document's enums and `GET /v1/catalog` are made from
//! them, the dashboard's start form reads the catalog, `beed collect --help` and the default
//! task text name each one. No other file keeps a copy that a new domain would have to edit.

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
    let served: serde_json::Value =
        serde_json::from_str(daemon::serve::api::catalog::openapi_document()).unwrap();
    let file: serde_json::Value = serde_json::from_str(daemon::serve::api::OPENAPI).unwrap();
    for (field, want, at_least) in [("domain", domains(), 2), ("method", methods(), 1)] {
        let mut found = Vec::new();
        enums(&served, field, &mut found);
        assert!(found.len() >= at_least, "{field}: {found:?}");
        for e in found {
            assert_eq!(e, want, "the served document's {field} enum");
        }
        let mut copies = Vec::new();
        enums(&file, field, &mut copies);
        assert!(
            copies.is_empty(),
            "openapi.json keeps a {field} list: {copies:?}"
        );
    }
}

#[test]
fn the_catalog_is_the_registries() {
    let c = serde_json::to_value(daemon::serve::api::catalog::catalog()).unwrap();
    let names = |k: &str| -> BTreeSet<String> {
        c[k].as_array()
            .unwrap()
            .iter()
            .map(|e| e["name"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names("domains"), domains());
    assert_eq!(names("methods"), methods());
    let random = c["methods"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "random");
    assert_eq!(random.unwrap()["learns"], false);
}

/// The start form's domain and method fields take their choices from the catalog: no line of
/// `FIELDS` lists them.
#[test]
fn dashboard_form_reads_the_catalog() {
    let js = include_str!("../../assets/app.js");
    for (field, from) in [("domain", "c.domains"), ("method", "c.methods")] {
        let key = format!("[\"{field}\", ");
        let line = js
            .lines()
            .find(|l| l.trim_start().starts_with(&key))
            .unwrap_or_else(|| panic!("app.js has no {field} field"));
        assert!(line.contains(from), "app.js's {field} choices: {line}");
        for d in domains().iter().chain(&methods()) {
            assert!(
                !line.contains(&format!("\"{d}\"")),
                "app.js lists {d}: {line}"
            );
        }
    }
    assert!(js.contains("\"/v1/catalog\""));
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
