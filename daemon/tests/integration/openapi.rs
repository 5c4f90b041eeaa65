//! Every route of the router is documented in `daemon/openapi.json`, with each of its methods,
//! and the document names no route the router lacks.

use std::collections::BTreeSet;

fn openapi_path(axum_path: &str) -> String {
    // axum's `{*rest}` wildcard is OpenAPI's `{rest}`.
    axum_path.replace("{*", "{")
}

#[test]
fn every_route_is_in_the_openapi_file_and_back() {
    let doc: serde_json::Value =
        serde_json::from_str(daemon::serve::api::OPENAPI).expect("openapi.json is JSON");
    assert_eq!(doc["openapi"].as_str().map(|s| &s[..2]), Some("3."));
    let paths = doc["paths"].as_object().expect("paths");
    let mut routed = BTreeSet::new();
    for (path, methods, _) in daemon::serve::api::route_table() {
        let p = openapi_path(path);
        let entry = paths
            .get(&p)
            .unwrap_or_else(|| panic!("route {path} is missing from openapi.json"));
        for m in methods {
            assert!(
                entry.get(*m).is_some(),
                "{} {path} is missing from openapi.json",
                m.to_uppercase()
            );
            routed.insert((p.clone(), m.to_string()));
        }
    }
    for (p, entry) in paths {
        for m in entry.as_object().unwrap().keys() {
            // `{v}.tar` is served by the `{v}` route (axum cannot match a suffix in a segment).
            let served_by = p.replace("{v}.tar", "{v}");
            assert!(
                routed.contains(&(served_by, m.clone())),
                "openapi.json documents {} {p}, which the router does not serve",
                m.to_uppercase()
            );
        }
    }
}

/// The dashboard's page and assets are not API: they are exempt, by name, and stay out of the
/// route table and of openapi.json.
#[test]
fn the_dashboard_routes_are_exempt_by_name() {
    assert_eq!(daemon::serve::api::PAGE_ROUTES, ["/", "/assets/{file}"]);
    let doc: serde_json::Value = serde_json::from_str(daemon::serve::api::OPENAPI).unwrap();
    for p in daemon::serve::api::PAGE_ROUTES {
        assert!(doc["paths"].get(p).is_none(), "{p} is in openapi.json");
        assert!(
            daemon::serve::api::route_table()
                .iter()
                .all(|(r, _, _)| *r != p),
            "{p} is in the API route table"
        );
    }
}
