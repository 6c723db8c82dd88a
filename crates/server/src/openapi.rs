//! The OpenAPI document of the API (`GET /openapi.json`), made from the
//! handlers' annotations.

use axum::http::header;
use axum::response::{IntoResponse, Response};

use crate::{routes, views, web};

#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "heatseek",
        description = "Search engine for 3D shapes (Shape Google: heat kernel signatures, bags of geometric words)."
    ),
    paths(
        routes::upload,
        routes::list_shapes,
        routes::get_shape,
        routes::get_model,
        routes::delete_shape,
        routes::similar,
        routes::search,
        routes::get_task,
        routes::list_tasks,
        routes::retrain,
        routes::vocabulary,
        routes::health,
        routes::metrics,
        openapi,
        web::thumbnail,
        web::shape_mesh,
        web::posted_mesh,
    ),
    components(schemas(
        views::ErrorBody,
        views::ErrorDetail,
        views::TaskView,
        views::StageView,
        views::Accepted,
        views::AcceptedMany,
        views::ShapeView,
        views::ShapePage,
        views::TaskPage,
        views::MatchView,
        views::SearchView,
        views::VocabularyInfo,
        views::VocabularyView,
        views::Health,
        views::StoreHealth,
        views::FeedHealth,
        views::StuckView,
        views::Deleted,
        routes::RetrainBody,
    )),
    modifiers(&BearerAuth)
)]
pub struct ApiDoc;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// This API's OpenAPI 3 document.
#[utoipa::path(get, path = "/openapi.json", tag = "operations",
    responses((status = 200, description = "OpenAPI 3 document", content_type = "application/json")))]
pub async fn openapi() -> Response {
    use utoipa::OpenApi;
    (
        [(header::CONTENT_TYPE, "application/json")],
        ApiDoc::openapi()
            .to_pretty_json()
            .unwrap_or_else(|_| "{}".into()),
    )
        .into_response()
}
