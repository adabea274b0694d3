//! Every route of the server as `(method, path template)`, in registration
//! order: what `/metrics` labels requests with and what `server::routes()`
//! lists. The route modules register exactly these (a test of `routes/`
//! holds the two equal), and nothing here depends on them.

pub(crate) const ROUTES: &[(&str, &str)] = &[
    ("GET", "/health"),
    ("GET", "/ready"),
    ("GET", "/metrics"),
    ("GET", "/v1/model"),
    ("POST", "/v1/episodes"),
    ("POST", "/v1/episodes/{id}/act"),
    ("GET", "/v1/episodes/{id}"),
    ("DELETE", "/v1/episodes/{id}"),
    ("POST", "/v1/act"),
];
