//! The request deadline: 408 `timeout` when a request, reading its body
//! included, takes longer than `--request-timeout` (`--admin-timeout` on the
//! admin API, whose uploads are large and slow). A tower layer of its own
//! rather than a `from_fn` middleware: no allocation per request.

use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::extract::Request;
use axum::response::{IntoResponse, Response};
use tower::{Layer, Service};

use super::error::ApiError;

/// How long a request may take, by route group.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DeadlineLayer {
    pub request: Duration,
    pub admin: Duration,
}

impl<S> Layer<S> for DeadlineLayer {
    type Service = Deadline<S>;

    fn layer(&self, inner: S) -> Deadline<S> {
        Deadline { inner, limits: *self }
    }
}

/// [`DeadlineLayer`] around a service.
#[derive(Debug, Clone)]
pub(crate) struct Deadline<S> {
    inner: S,
    limits: DeadlineLayer,
}

impl<S> Service<Request> for Deadline<S>
where
    S: Service<Request, Response = Response>,
{
    type Response = Response;
    type Error = S::Error;
    type Future = DeadlineFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Self::Future {
        let limit = if req.uri().path().starts_with("/v1/admin/") {
            self.limits.admin
        } else {
            self.limits.request
        };
        DeadlineFuture {
            inner: tokio::time::timeout(limit, self.inner.call(req)),
            seconds: limit.as_secs_f64(),
        }
    }
}

pin_project_lite::pin_project! {
    /// The inner answer, or a 408 once the deadline passed.
    pub(crate) struct DeadlineFuture<F> {
        #[pin]
        inner: tokio::time::Timeout<F>,
        seconds: f64,
    }
}

impl<F, E> Future for DeadlineFuture<F>
where
    F: Future<Output = Result<Response, E>>,
{
    type Output = Result<Response, E>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        match this.inner.poll(cx) {
            Poll::Ready(Ok(answer)) => Poll::Ready(answer),
            Poll::Ready(Err(_elapsed)) => Poll::Ready(Ok(ApiError::Timeout(*this.seconds).into_response())),
            Poll::Pending => Poll::Pending,
        }
    }
}
