//! The v1 routes, one module each, merged here with the JSON 404 and 405.
//!
//! Each module lists its routes as [`Route`]s (method, path template,
//! handler); the router and the public route table ([`table`]) are both
//! built from those lists, so the table cannot miss a route the server
//! answers, nor list one it does not.

mod act;
mod episodes;
mod health;
mod metrics;
mod model;

use std::sync::OnceLock;

use axum::Router;
use axum::handler::Handler;
use axum::http::{Method, Uri};
use axum::routing::{self, MethodRouter};

use super::error::ApiError;
use super::state::AppState;

/// One route: an HTTP method, a path template (axum syntax, `{id}`) and
/// its handler.
#[derive(Debug)]
struct Route {
    method: &'static str,
    path: &'static str,
    handler: MethodRouter<AppState>,
}

impl Route {
    fn get<H: Handler<T, AppState>, T: 'static>(path: &'static str, handler: H) -> Route {
        Route {
            method: "GET",
            path,
            handler: routing::get(handler),
        }
    }

    fn post<H: Handler<T, AppState>, T: 'static>(path: &'static str, handler: H) -> Route {
        Route {
            method: "POST",
            path,
            handler: routing::post(handler),
        }
    }

    fn delete<H: Handler<T, AppState>, T: 'static>(path: &'static str, handler: H) -> Route {
        Route {
            method: "DELETE",
            path,
            handler: routing::delete(handler),
        }
    }
}

/// Every route of the server.
fn all() -> Vec<Route> {
    [
        health::routes(),
        metrics::routes(),
        model::routes(),
        episodes::routes(),
        act::routes(),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Every route as `(method, path template)`, in registration order. (`GET`
/// routes also answer `HEAD`, as axum does.)
pub(crate) fn table() -> &'static [(&'static str, &'static str)] {
    static TABLE: OnceLock<Vec<(&'static str, &'static str)>> = OnceLock::new();
    TABLE.get_or_init(|| all().iter().map(|r| (r.method, r.path)).collect())
}

/// Every route, with JSON answers for unknown paths and wrong methods.
pub(crate) fn router() -> Router<AppState> {
    // Two routes on one path (GET and DELETE an episode) merge into one.
    all()
        .into_iter()
        .fold(Router::new(), |router, r| router.route(r.path, r.handler))
        // After the routes: it applies to the routes registered so far.
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(not_found)
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound {
        path: uri.path().to_string(),
    }
}

async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method.to_string())
}
