//! `texsearch serve` with the experiment's own target preview image
//! (`[preview] image`): the preview page names the server's fixed route,
//! the route serves the image's grey levels (as the lab window shows
//! them), and a file changed after the server started is refused, not
//! served.

mod online_support;

use online_support::{http, Server, Study};

use serde_json::{json, Value};

/// A colour image whose grey levels (Rec. 709 luma) the test computes itself.
fn rgb(x: u32, y: u32) -> [u8; 3] {
    [
        (x * 5 % 256) as u8,
        (y * 9 % 256) as u8,
        ((x + y) * 3 % 256) as u8,
    ]
}

fn luma_709(p: [u8; 3]) -> f64 {
    0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])
}

async fn post(server: &Server, path: &str, body: &Value) -> (u16, Value) {
    let (status, text) = http("POST", &server.url(path), &[], &body.to_string()).await;
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

async fn get_bytes(server: &Server, path: &str) -> (u16, Option<String>, Vec<u8>) {
    use http_body_util::BodyExt;
    let client = hyper_util::client::legacy::Client::builder(hyper_util::rt::TokioExecutor::new())
        .build_http::<http_body_util::Full<hyper::body::Bytes>>();
    let request = hyper::Request::builder()
        .method("GET")
        .uri(server.url(path))
        .body(http_body_util::Full::default())
        .unwrap();
    let response = client.request(request).await.unwrap();
    let status = response.status().as_u16();
    let content_type = response
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string());
    let bytes = response.into_body().collect().await.unwrap().to_bytes();
    (status, content_type, bytes.to_vec())
}

#[tokio::test]
async fn the_preview_page_serves_the_named_image_and_refuses_it_once_changed() {
    let study = Study::new(
        2,
        "[preview]\nshow = \"once\"\nimage = \"look-for-this.png\"\ntext = \"Find this.\"\n",
    );
    let file = study.dir.path().join("look-for-this.png");
    let (w, h) = (90u32, 50u32);
    image::RgbImage::from_fn(w, h, |x, y| image::Rgb(rgb(x, y)))
        .save(&file)
        .unwrap();
    let server = Server::start(&study, 0, 1);
    let token = server.invitations[0].1.clone();
    let client = json!({
        "user_agent": "scripted test client",
        "screen_width_css": 800.0, "screen_height_css": 600.0,
        "device_pixel_ratio": 1.0,
        "canvas_width_px": 800, "canvas_height_px": 600,
        "refresh_hz": 60.0, "fullscreen": true,
    });
    let (status, opened) = post(
        &server,
        "/api/open",
        &json!({"token": token, "tab": "tab1", "client": client}),
    )
    .await;
    assert_eq!(status, 200, "{opened}");
    // Preloaded with the stimuli, and no layout's target cut-out.
    let images: Vec<&str> = opened["images"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(images.contains(&"/preview-image"), "{images:?}");
    assert!(!images.iter().any(|i| i.contains("target")), "{images:?}");
    assert_eq!(opened["screen"]["id"], "instructions");
    // Leave the instructions: the preview page shows the named image.
    let screen = &opened["screen"];
    let events = json!([
        {"k": "f", "t": 1000.0, "n": screen["n"], "s": screen["id"]},
        {"k": "d", "t": 1500.0, "x": 10.0, "y": 10.0},
    ]);
    let (status, r) = post(
        &server,
        "/api/events",
        &json!({"token": token, "tab": "tab1", "run": opened["run"], "first": opened["next_seq"], "events": events}),
    )
    .await;
    assert_eq!(status, 200, "{r}");
    assert_eq!(r["screen"]["id"], "preview", "{r}");
    let view = &r["screen"]["view"];
    assert_eq!(view["kind"], "image", "{view}");
    assert_eq!(view["image"], "/preview-image", "{view}");
    assert_eq!(view["paragraphs"], json!(["Find this."]));

    // The route serves the image's grey levels as an 8-bit grey PNG.
    let (status, content_type, bytes) = get_bytes(&server, "/preview-image").await;
    assert_eq!(status, 200);
    assert_eq!(content_type.as_deref(), Some("image/png"));
    let served = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).unwrap();
    let image::DynamicImage::ImageLuma8(grey) = served else {
        panic!("expected an 8-bit grey PNG, got {:?}", served.color());
    };
    assert_eq!(grey.dimensions(), (w, h));
    for (x, y, p) in grey.enumerate_pixels() {
        let want = luma_709(rgb(x, y));
        assert!(
            (f64::from(p.0[0]) - want).abs() <= 0.5 + 1e-3,
            "({x}, {y}): served {}, luma {want}",
            p.0[0]
        );
    }

    // Changed on disk after the server started: refused, not served.
    image::RgbImage::from_pixel(w, h, image::Rgb([255, 0, 0]))
        .save(&file)
        .unwrap();
    let (status, _, body) = get_bytes(&server, "/preview-image").await;
    assert_eq!(status, 500, "{}", String::from_utf8_lossy(&body));
    assert!(image::load_from_memory(&body).is_err());
}

#[tokio::test]
async fn without_a_named_image_the_route_is_not_found() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 0);
    let (status, _, _) = get_bytes(&server, "/preview-image").await;
    assert_eq!(status, 404);
}

#[test]
fn a_server_does_not_start_with_an_unreadable_preview_image() {
    let study = Study::new(2, "[preview]\nshow = \"once\"\nimage = \"missing.png\"\n");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("serve")
        .arg(&study.experiment)
        .args(["--listen", "127.0.0.1:0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("exp.toml")
            && stderr.contains("preview.image")
            && stderr.contains("missing.png"),
        "{stderr}"
    );
}
