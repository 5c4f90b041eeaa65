//! `GET /v1/catalog`: the domains and methods this build knows, from their registries
//! (`sim::DOMAINS`, `bee::Method::ALL`), so the dashboard and clients never keep a copy; and
//! the OpenAPI document as served, whose `domain` and `method` enums are filled from the same
//! registries.

use axum::Json;
use serde::Serialize;
use serde_json::Value;
use std::sync::OnceLock;

/// One domain of the catalog.
#[derive(Serialize)]
pub struct DomainEntry {
    /// The name runs give as `domain`.
    pub name: &'static str,
    /// The task text a run records when its config names none.
    pub default_task: String,
}

/// One method of the catalog.
#[derive(Serialize)]
pub struct MethodEntry {
    /// The name runs give as `method`.
    pub name: &'static str,
    /// Whether it trains models between episodes (Random does not).
    pub learns: bool,
    /// Whether a run of it needs example images.
    pub needs_examples: bool,
}

/// What `GET /v1/catalog` returns.
#[derive(Serialize)]
pub struct Catalog {
    /// Every domain, in the registry's order.
    pub domains: Vec<DomainEntry>,
    /// Every method, in the registry's order.
    pub methods: Vec<MethodEntry>,
}

/// The catalog of this build.
pub fn catalog() -> Catalog {
    let sim = sim::SimConfig::default();
    Catalog {
        domains: sim::DOMAINS
            .iter()
            .map(|&name| DomainEntry {
                name,
                default_task: sim::default_task(name, &sim).expect("a registered domain"),
            })
            .collect(),
        methods: bee::Method::ALL
            .iter()
            .map(|m| MethodEntry {
                name: m.as_str(),
                learns: m.learns(),
                needs_examples: m.needs_examples(),
            })
            .collect(),
    }
}

/// `GET /v1/catalog`.
pub async fn show() -> Json<Catalog> {
    Json(catalog())
}

/// `daemon/openapi.json` with every `domain` and `method` property's `enum` set to the
/// registries (the file itself lists neither, so a new domain or method edits only its own
/// files and its registry).
pub fn openapi_document() -> &'static str {
    static DOC: OnceLock<String> = OnceLock::new();
    DOC.get_or_init(|| {
        let mut doc: Value = serde_json::from_str(super::OPENAPI).expect("openapi.json is JSON");
        let names = |v: Vec<&str>| Value::from(v.into_iter().map(Value::from).collect::<Vec<_>>());
        let domains = names(sim::DOMAINS.to_vec());
        let methods = names(bee::Method::ALL.iter().map(|m| m.as_str()).collect());
        fill_enums(&mut doc, &[("domain", &domains), ("method", &methods)]);
        serde_json::to_string_pretty(&doc).expect("JSON")
    })
}

/// Sets `enum` on every string-typed property named one of `fields`, anywhere in `v`.
fn fill_enums(v: &mut Value, fields: &[(&str, &Value)]) {
    match v {
        Value::Object(m) => {
            for (k, x) in m.iter_mut() {
                if let Some((_, e)) = fields.iter().find(|(f, _)| f == k) {
                    if x.get("type").and_then(Value::as_str) == Some("string") {
                        x["enum"] = (*e).clone();
                    }
                }
                fill_enums(x, fields);
            }
        }
        Value::Array(a) => a.iter_mut().for_each(|x| fill_enums(x, fields)),
        _ => {}
    }
}
