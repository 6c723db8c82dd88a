//! End-to-end: bad input of every kind sent to the real `heatseek serve`
//! binary gets its status and JSON error and loses nothing.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use crate::common::{call, get, Server};
use heatseek_mesh::shapes::icosphere;
use heatseek_mesh::write;

/// A request (method, path, body and its content type, headers) and the
/// status and error code it must be answered with.
type Refusal<'a> = (
    &'a str,
    String,
    Option<(&'a [u8], &'a str)>,
    &'a [(&'a str, &'a str)],
    u16,
    &'a str,
);

/// Sends a request head declaring `length` bytes, then only a little of the
/// body, and reads the status line: the server must answer without reading
/// the rest.
fn declared_length_status(base: &str, path: &str, length: u64) -> u16 {
    let addr = base.strip_prefix("http://").unwrap();
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer admin-secret\r\nContent-Type: application/octet-stream\r\nContent-Length: {length}\r\n\r\n"
    )
    .unwrap();
    let _ = s.write_all(&[b'v'; 4096]);
    let mut buf = [0u8; 1024];
    let n = s.read(&mut buf).unwrap();
    let head = String::from_utf8_lossy(&buf[..n]);
    head.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// Sends a chunked body (no declared length) of `n` bytes and reads the
/// status line.
fn chunked_status(base: &str, path: &str, n: usize) -> u16 {
    let addr = base.strip_prefix("http://").unwrap();
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let mut req = format!(
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer admin-secret\r\nContent-Type: application/octet-stream\r\nTransfer-Encoding: chunked\r\n\r\n{n:x}\r\n"
    )
    .into_bytes();
    req.extend(std::iter::repeat_n(b' ', n));
    req.extend_from_slice(b"\r\n0\r\n\r\n");
    s.write_all(&req).unwrap();
    let mut buf = [0u8; 1024];
    let k = s.read(&mut buf).unwrap();
    let head = String::from_utf8_lossy(&buf[..k]);
    assert!(
        head.contains("payload_too_large") || !head.contains("\r\n\r\n{"),
        "{head}"
    );
    head.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn bad_input_gets_its_status_and_json_error_and_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = Server::start(
        &data,
        &[
            ("HEATSEEK_SERVER__ADMIN_KEY", "admin-secret"),
            ("HEATSEEK_SERVER__READ_KEY", "read-secret"),
            ("HEATSEEK_SERVER__MAX_BODY_BYTES", "2000000"),
        ],
    );
    let admin = [("Authorization", "Bearer admin-secret")];
    let reader = [("Authorization", "Bearer read-secret")];
    let good = write::obj(&icosphere(1.0, 3));
    let a = call(
        "POST",
        &server.url("/shapes?name=good.obj&wait=true"),
        Some((&good, "model/obj")),
        &admin,
    );
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    let good_id = a.json()["shape"].as_u64().unwrap();

    // Every broken file of the loader's table, uploaded and searched.
    for case in heatseek_mesh::testdata::broken_inputs() {
        let name = case.name.map_or(String::new(), |n| format!("?name={n}"));
        let want = match case.code {
            "empty_input" => 400,
            "unknown_format" => 415,
            "too_many_vertices" | "too_many_faces" | "too_many_instances" => 413,
            _ => 422,
        };
        let a = call(
            "POST",
            &server.url(&format!("/shapes{name}")),
            Some((&case.bytes, "application/octet-stream")),
            &admin,
        );
        assert_eq!(
            a.status,
            want,
            "{}: {}",
            case.what,
            String::from_utf8_lossy(&a.bytes)
        );
        let code = a.error_code();
        let expected = if case.code == "empty_input" {
            "empty_body"
        } else {
            case.code
        };
        assert_eq!(code, expected, "{}", case.what);
        let s = call(
            "POST",
            &server.url(&format!(
                "/search{name}{}method=shapedna",
                if name.is_empty() { "?" } else { "&" }
            )),
            Some((&case.bytes, "application/octet-stream")),
            &reader,
        );
        assert_eq!(
            s.status,
            want,
            "search {}: {}",
            case.what,
            String::from_utf8_lossy(&s.bytes)
        );
    }
    // A mesh of 42 vertices, once refused as too coarse for the spectrum,
    // is refined to the working resolution and searched like any other.
    let coarse = write::off(&icosphere(1.0, 1));
    let a = call(
        "POST",
        &server.url("/search?method=shapedna&k=1&name=coarse.off"),
        Some((&coarse, "application/octet-stream")),
        &reader,
    );
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.bytes));
    assert_eq!(a.json()["matches"][0]["id"], good_id);
    // Refusals, each with its status and error code.
    let similar = |q: &str| format!("/shapes/{good_id}/similar?{q}");
    let tiny: &[u8] = b"v 0 0 0\n";
    let octet = "application/octet-stream";
    let wrong: &[(&str, &str)] = &[("Authorization", "Bearer wrong")];
    let nope: &[(&str, &str)] = &[("Authorization", "Bearer nope")];
    let good_id_path = format!("/shapes/{good_id}");
    #[rustfmt::skip]
    let refusals: Vec<Refusal> = vec![
        // unknown formats: by parameter and by content type
        ("POST", "/shapes?format=dwg".into(), Some((&good, octet)), &admin, 415, "unknown_format"),
        ("POST", "/shapes".into(), Some((&good, "image/png")), &admin, 415, "unknown_format"),
        // malformed multipart bodies
        ("POST", "/shapes".into(), Some((b"--nope\r\ngarbage", "multipart/form-data; boundary=nope")), &admin, 400, "malformed_multipart"),
        ("POST", "/shapes".into(), Some((b"x", "multipart/form-data")), &admin, 400, "malformed_multipart"),
        // bad parameters and routes
        ("GET", similar("method=magic"), None, &reader, 400, "unknown_method"),
        ("GET", similar("k=many"), None, &reader, 400, "invalid_parameter"),
        ("GET", "/shapes/abc".into(), None, &reader, 400, "invalid_id"),
        ("GET", "/tasks?status=sleeping".into(), None, &reader, 400, "invalid_parameter"),
        ("GET", "/no/such/route".into(), None, &reader, 404, "route_not_found"),
        ("PUT", "/shapes".into(), None, &admin, 405, "method_not_allowed"),
        ("POST", "/vocabulary/retrain".into(), Some((b"{\"words\": 1}", "application/json")), &admin, 400, "invalid_parameter"),
        ("POST", "/vocabulary/retrain".into(), Some((b"{words", "application/json")), &admin, 400, "malformed_json"),
        // keys: none, wrong, a read key for a write (tiny bodies: a refused
        // request's body is not read)
        ("POST", "/shapes?name=x.obj".into(), Some((tiny, "model/obj")), &[], 401, "missing_key"),
        ("POST", "/shapes?name=x.obj".into(), Some((tiny, "model/obj")), wrong, 403, "invalid_key"),
        ("POST", "/shapes?name=x.obj".into(), Some((tiny, "model/obj")), &reader, 403, "invalid_key"),
        ("DELETE", good_id_path, None, &reader, 403, "invalid_key"),
        ("GET", "/shapes".into(), None, &[], 401, "missing_key"),
        ("GET", "/shapes".into(), None, nope, 403, "invalid_key"),
        // searches by bags without a vocabulary
        ("POST", "/search?name=q.obj".into(), Some((tiny, "model/obj")), &reader, 409, "no_vocabulary"),
    ];
    for (method, path, body, headers, status, code) in &refusals {
        let a = call(method, &server.url(path), *body, headers);
        assert_eq!(
            (a.status, a.error_code().as_str()),
            (*status, *code),
            "{method} {path}: {}",
            String::from_utf8_lossy(&a.bytes)
        );
        if *status == 401 {
            assert_eq!(a.header("www-authenticate"), Some("Bearer"), "{path}");
        }
    }
    assert_eq!(
        call("GET", &server.url("/shapes"), None, &admin).status,
        200,
        "the admin key reads too"
    );
    // Too large: a declared 1 GB body is refused before it is read, and a
    // body over the limit without a declared length as well.
    for path in ["/shapes", "/search"] {
        assert_eq!(
            declared_length_status(&server.base, path, 1 << 30),
            413,
            "{path}"
        );
    }
    assert_eq!(
        chunked_status(&server.base, "/shapes?name=big.obj", 2_000_001),
        413
    );
    assert_eq!(
        chunked_status(
            &server.base,
            "/search?name=big.obj&method=shapedna",
            2_000_001
        ),
        413
    );
    // Afterwards: healthy, and exactly the one good shape is stored.
    let h = get(&server.url("/health"));
    assert_eq!(h.status, 200);
    assert_eq!(h.json()["status"], "ok");
    assert_eq!(h.json()["shapes"], 1);
    let list = call("GET", &server.url("/shapes"), None, &reader).json();
    assert_eq!(list["total"], 1);
    assert_eq!(list["results"][0]["id"], good_id);
    let failed = call("GET", &server.url("/tasks?status=failed"), None, &reader).json();
    assert!(
        failed["results"].as_array().unwrap().is_empty(),
        "bad uploads were refused, not enqueued"
    );
    assert!(h.header("x-request-id").is_some_and(|v| !v.is_empty()));
}
