//! The v1 routes, one module each, merged here with the JSON 404 and 405.
//!
//! Each module lists its routes as [`Route`]s (method, path template,
//! handler), merged into the router; the route table of `super::paths`
//! lists the same, in the same order (a test below holds them equal), so
//! that it cannot miss a route the server answers, nor list one it does not.

mod act;
mod admin;
mod episodes;
mod health;
mod metrics;
mod model;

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

    fn put<H: Handler<T, AppState>, T: 'static>(path: &'static str, handler: H) -> Route {
        Route {
            method: "PUT",
            path,
            handler: routing::put(handler),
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

/// The v1 routes (no admin API).
pub(crate) fn router() -> Router<AppState> {
    register(all(), super::paths::ROUTES)
}

/// The admin API's routes.
pub(crate) fn admin_router() -> Router<AppState> {
    register(admin::routes(), super::paths::ADMIN_ROUTES)
}

fn register(routes: Vec<Route>, table: &[(&str, &str)]) -> Router<AppState> {
    debug_assert!(
        routes.iter().map(|r| (r.method, r.path)).eq(table.iter().copied()),
        "the route table of server::paths differs from the routes registered"
    );
    // Two routes on one path (GET and DELETE an episode) merge into one.
    routes
        .into_iter()
        .fold(Router::new(), |router, r| router.route(r.path, r.handler))
}

/// JSON answers for unknown paths and wrong methods, added once every
/// route is in `router`.
pub(crate) fn with_fallbacks(router: Router<AppState>) -> Router<AppState> {
    // After the routes: it applies to the routes registered so far.
    router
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

#[cfg(test)]
mod tests {
    #[test]
    fn the_route_table_lists_every_route_registered() {
        let registered: Vec<(&str, &str)> = super::all().iter().map(|r| (r.method, r.path)).collect();
        assert_eq!(registered, crate::server::paths::ROUTES);
        let admin: Vec<(&str, &str)> = super::admin::routes().iter().map(|r| (r.method, r.path)).collect();
        assert_eq!(admin, crate::server::paths::ADMIN_ROUTES);
    }
}
