//! `/v1/admin`: the models of a running server (docs/formats.md §4.3).
//! Registered only when the server has an admin token; every request must
//! carry it as `Authorization: Bearer TOKEN` (401 without, 403 wrong).

use std::path::{Path, PathBuf};

use axum::body::Body;
use axum::extract::{FromRequestParts, State};
use axum::http::request::Parts;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use tokio::io::AsyncWriteExt;

use super::Route;
use crate::server::error::ApiError;
use crate::server::extract;
use crate::server::lifecycle::load_file;
use crate::server::models::ModelSource;
use crate::server::state::AppState;

pub(super) fn routes() -> Vec<Route> {
    vec![
        Route::get("/v1/admin/models", models_list),
        Route::post("/v1/admin/models", models_upload),
        Route::delete("/v1/admin/models/{fingerprint}", models_delete),
        Route::put("/v1/admin/active", active_put),
    ]
}

/// A request that presented the admin token.
#[derive(Debug)]
struct Admin;

impl FromRequestParts<AppState> for Admin {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, app: &AppState) -> Result<Self, ApiError> {
        let Some(token) = &app.settings.admin_token else {
            // Not registered without a token; refuse anyway if it were.
            return Err(ApiError::Forbidden);
        };
        // The scheme's name is case-insensitive (RFC 9110 §11.1).
        let presented = parts
            .headers
            .get(header::AUTHORIZATION)
            .map(|v| v.as_bytes())
            .filter(|v| v.len() > 7 && v[..7].eq_ignore_ascii_case(b"bearer "))
            .map(|v| &v[7..])
            .ok_or(ApiError::Unauthorized)?;
        if token.matches(presented) {
            Ok(Admin)
        } else {
            tracing::warn!("admin request with a wrong token");
            Err(ApiError::Forbidden)
        }
    }
}

/// 200 `{"active", "canary", "models": [...]}`, each model with its live
/// episodes (with Redis, every replica's).
async fn models_list(_: Admin, State(app): State<AppState>) -> Result<Response, ApiError> {
    let catalog = app.catalog();
    let mut models = Vec::new();
    for m in catalog.models() {
        let live = app.stored("live", app.store.live_on(m.key())).await?;
        let mut entry = serde_json::to_value(m.entry(&catalog)).map_err(|e| ApiError::Internal(e.to_string()))?;
        entry["live_episodes"] = json!(live);
        models.push(entry);
    }
    let body = json!({
        "active": &**catalog.active().fingerprint(),
        "canary": catalog.canary().map(|c| json!({ "fingerprint": &**c.model.fingerprint(), "share": c.share })),
        "models": models,
    });
    Ok(extract::Json(body).into_response())
}

/// A temporary file, removed when dropped.
#[derive(Debug)]
struct Upload(PathBuf);

impl Drop for Upload {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl Upload {
    /// A new empty file in the system's temporary directory.
    async fn create(app: &AppState) -> Result<(Upload, tokio::fs::File), ApiError> {
        let dir = std::env::temp_dir();
        for _ in 0..8 {
            let name = format!(
                "bftq-upload-{}-{:016x}.part",
                std::process::id(),
                app.store.fresh_seed()
            );
            let path = dir.join(name);
            let mut options = tokio::fs::OpenOptions::new();
            options.write(true).create_new(true);
            // Readable by this user alone: the system's temporary directory is shared.
            #[cfg(unix)]
            options.mode(0o600);
            match options.open(&path).await {
                Ok(file) => return Ok((Upload(path), file)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(ApiError::Internal(format!(
                        "cannot create an upload file in {}: {e}",
                        dir.display()
                    )));
                }
            }
        }
        Err(ApiError::Internal("cannot name an upload file".into()))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

/// The model file's bytes, streamed to a temporary file (at most
/// `--admin-body-limit`), checked as `bftq serve --model` checks a file,
/// then added: 201, or 200 if a model with its fingerprint is loaded. A
/// refused file is 422 with the loader's message, and changes nothing.
async fn models_upload(
    _: Admin,
    State(app): State<AppState>,
    headers: axum::http::HeaderMap,
    body: Body,
) -> Result<Response, ApiError> {
    let limit = app.settings.admin_body_limit;
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit) {
        return Err(ApiError::PayloadTooLarge);
    }
    // One upload at a time: each holds a file on disk and, while it is
    // checked, the model in memory.
    let _one = app.models.uploads.lock().await;
    let (upload, mut file) = Upload::create(&app).await?;
    let mut body = body;
    let mut written: u64 = 0;
    let io = |e: std::io::Error| ApiError::Internal(format!("cannot write the upload: {e}"));
    while let Some(frame) = body.frame().await {
        let frame = frame.map_err(|e| ApiError::MalformedJson(format!("cannot read the body: {e}")))?;
        let Ok(chunk) = frame.into_data() else { continue };
        written += chunk.len() as u64;
        if written > limit {
            return Err(ApiError::PayloadTooLarge);
        }
        file.write_all(&chunk).await.map_err(io)?;
    }
    file.flush().await.map_err(io)?;
    drop(file);
    let (model, fingerprint) = load_file(upload.path()).await.map_err(|why| {
        // The loader names the temporary file: the client sent bytes.
        let why = why.replace(&upload.path().display().to_string(), "the uploaded model");
        ApiError::InvalidModel(why)
    })?;
    drop(upload);
    let (served, added) = app
        .add_model(model, &fingerprint, ModelSource::Upload)
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let catalog = app.catalog();
    let mut entry = serde_json::to_value(served.entry(&catalog)).map_err(|e| ApiError::Internal(e.to_string()))?;
    entry["created"] = json!(added);
    entry["bytes"] = json!(written);
    let status = if added { StatusCode::CREATED } else { StatusCode::OK };
    Ok((status, extract::Json(entry)).into_response())
}

/// 204; 409 while the model is active, the canary, or has live episodes.
async fn models_delete(
    _: Admin,
    State(app): State<AppState>,
    axum::extract::Path(fingerprint): axum::extract::Path<String>,
) -> Result<StatusCode, ApiError> {
    app.remove_model(&fingerprint).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActiveBody {
    fingerprint: String,
    canary: Option<CanaryBody>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct CanaryBody {
    fingerprint: String,
    share: f64,
}

/// 200 `{"active", "canary"}`: new episodes go to `fingerprint`, or to the
/// canary for its share of them; stateless acts without `model` to
/// `fingerprint`. Live episodes stay on their own models.
async fn active_put(
    _: Admin,
    State(app): State<AppState>,
    extract::Json(body): extract::Json<ActiveBody>,
) -> Result<Response, ApiError> {
    let canary = body.canary.as_ref().map(|c| (c.fingerprint.as_str(), c.share));
    app.activate(&body.fingerprint, canary).await?;
    let answer: Value = json!({ "active": body.fingerprint, "canary": body.canary });
    Ok(extract::Json(answer).into_response())
}
