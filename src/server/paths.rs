//! Every route of the server as `(method, path template)`, in registration
//! order: what `/metrics` labels requests with and what `server::routes()`
//! (and `server::admin_routes()`, present with an admin token) lists. The route modules register exactly these (a test of `routes/`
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
    ("POST", "/v1/episodes/{id}/feedback"),
    ("POST", "/v1/act"),
];

/// The admin API: registered only when the server has an admin token.
pub(crate) const ADMIN_ROUTES: &[(&str, &str)] = &[
    ("GET", "/v1/admin/models"),
    ("POST", "/v1/admin/models"),
    ("DELETE", "/v1/admin/models/{fingerprint}"),
    ("PUT", "/v1/admin/active"),
];
