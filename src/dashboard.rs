//! The browser dashboard: static assets under `web/`, embedded in the binary (works
//! offline, no CDN), served at `/` and `/assets/…`.

use axum::{
    extract::Path,
    http::{header, StatusCode},
    response::{IntoResponse, Response},
    routing::get,
    Router,
};
use rust_embed::RustEmbed;

#[derive(RustEmbed)]
#[folder = "web/"]
struct Assets;

/// Routes of the dashboard; merge into the service's router.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new()
        .route("/", get(|| async { asset("index.html") }))
        .route(
            "/assets/{*path}",
            get(|Path(path): Path<String>| async move { asset(&path) }),
        )
}

fn asset(path: &str) -> Response {
    match Assets::get(path) {
        Some(file) => {
            let mime = mime_guess::from_path(path).first_or_octet_stream();
            (
                [
                    (header::CONTENT_TYPE, mime.as_ref().to_string()),
                    // embedded in the binary: revalidate so an upgrade is seen at once
                    (header::CACHE_CONTROL, "no-cache".to_string()),
                ],
                file.data,
            )
                .into_response()
        }
        None => (StatusCode::NOT_FOUND, "no such asset").into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::Body;
    use axum::http::Request;
    use tower::ServiceExt;

    async fn get(path: &str) -> (StatusCode, String, String) {
        let response = router::<()>()
            .oneshot(Request::get(path).body(Body::empty()).expect("request"))
            .await
            .expect("response");
        let status = response.status();
        let mime = response
            .headers()
            .get(header::CONTENT_TYPE)
            .map(|v| v.to_str().unwrap_or_default().to_string())
            .unwrap_or_default();
        let bytes = axum::body::to_bytes(response.into_body(), usize::MAX)
            .await
            .expect("body");
        (status, mime, String::from_utf8_lossy(&bytes).into_owned())
    }

    #[tokio::test]
    async fn index_loads_the_app_and_the_vendored_chart_library() {
        let (status, mime, body) = get("/").await;
        assert_eq!(status, StatusCode::OK);
        assert!(mime.starts_with("text/html"), "{mime}");
        for asset in ["/assets/js/app.js", "/assets/vendor/uPlot.iife.min.js"] {
            assert!(body.contains(asset), "index.html references {asset}");
            let (status, mime, _) = get(asset).await;
            assert_eq!(status, StatusCode::OK, "{asset}");
            assert!(mime.contains("javascript"), "{asset}: {mime}");
        }
    }

    #[tokio::test]
    async fn unknown_asset_is_404() {
        let (status, _, _) = get("/assets/no/such.js").await;
        assert_eq!(status, StatusCode::NOT_FOUND);
    }

    #[tokio::test]
    async fn every_module_the_app_imports_is_served() {
        let mut checked = 0;
        for file in Assets::iter().filter(|f| f.starts_with("js/")) {
            let (_, _, source) = get(&format!("/assets/{file}")).await;
            for import in source
                .lines()
                .filter_map(|l| l.trim().strip_prefix("import "))
                .filter_map(|l| l.split("from '").nth(1))
                .filter_map(|l| l.strip_suffix("';"))
            {
                let target = format!("js/{}", import.trim_start_matches("./"));
                assert!(
                    Assets::get(&target).is_some(),
                    "{file} imports missing {import}"
                );
                checked += 1;
            }
        }
        assert!(
            checked >= 10,
            "only {checked} imports found: is the parser stale?"
        );
    }

    /// No user text inserted as HTML: the dashboard's own scripts build the DOM from text
    /// nodes only (the vendored library is excluded).
    #[test]
    fn scripts_never_parse_strings_as_html() {
        for file in Assets::iter().filter(|f| f.starts_with("js/")) {
            let source = Assets::get(&file).expect("asset").data;
            let source = String::from_utf8_lossy(&source);
            for sink in [
                "innerHTML",
                "outerHTML",
                "insertAdjacentHTML",
                "document.write",
            ] {
                assert!(!source.contains(sink), "{file} uses {sink}");
            }
        }
    }
}
