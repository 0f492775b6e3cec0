//! `/`: the status page for people in the cell (plain HTML + JavaScript, no build step).

use axum::http::header;
use axum::response::{IntoResponse, Response};

const PAGE: &str = include_str!("status.html");

/// `GET /`.
pub async fn index() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
            // Same-origin only: the page loads nothing from elsewhere and is not framed.
            (
                header::CONTENT_SECURITY_POLICY,
                "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; img-src 'self'; frame-ancestors 'none'",
            ),
        ],
        PAGE,
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::super::testing::{event, get};
    use super::super::{ServeConfig, router, serve_on};
    use crate::hub::Hub;
    use machine_state::{Alarm, Execution, MachineFields};
    use std::path::PathBuf;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    #[tokio::test]
    async fn the_page_is_served_as_html_and_sets_text_only_through_text_content() {
        let app = router(Hub::new("c", Vec::new()), &ServeConfig::default());
        let (s, ctype, body) = get(&app, "/", &[]).await;
        assert_eq!(s, axum::http::StatusCode::OK);
        assert_eq!(ctype, "text/html; charset=utf-8");
        let page = String::from_utf8(body).unwrap();
        assert!(page.contains("new EventSource('/events"));
        for risky in [
            "innerHTML",
            "outerHTML",
            "insertAdjacentHTML",
            "document.write",
            "eval(",
        ] {
            assert!(!page.contains(risky), "the page uses {risky}");
        }
    }

    /// The Chromium binary: `$TEND_CHROMIUM`, else the first of the usual names on `PATH`.
    fn chromium() -> PathBuf {
        if let Some(p) = std::env::var_os("TEND_CHROMIUM") {
            return PathBuf::from(p);
        }
        let names = [
            "chromium",
            "chromium-browser",
            "google-chrome",
            "google-chrome-stable",
            "chrome",
            "headless_shell",
        ];
        let path = std::env::var_os("PATH").unwrap_or_default();
        for dir in std::env::split_paths(&path) {
            for n in names {
                let p = dir.join(n);
                if p.is_file() {
                    return p;
                }
            }
        }
        panic!(
            "no Chromium found on PATH (looked for {names:?}): install it with `apt-get install chromium` \
             (Debian; CI's .ci/run does), or set TEND_CHROMIUM to the browser's path"
        );
    }

    /// A headless Chromium on `url`, driven over the DevTools protocol (a minimal WebSocket
    /// client: the page keeps an SSE stream open, which `--dump-dom --virtual-time-budget`
    /// waits on forever).
    struct Browser {
        child: std::process::Child,
        ws: std::net::TcpStream,
        profile: PathBuf,
        next_id: u64,
    }

    /// A blocking HTTP GET of `path` on the DevTools port; the body (by its Content-Length:
    /// the DevTools server keeps the connection open).
    fn http_get(port: u16, path: &str) -> String {
        use std::io::{Read as _, Write as _};
        let mut c = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        write!(c, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n").unwrap();
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        loop {
            let n = c.read(&mut chunk).unwrap();
            assert!(n > 0, "the DevTools server closed the connection");
            buf.extend_from_slice(&chunk[..n]);
            let text = String::from_utf8_lossy(&buf).into_owned();
            if let Some((head, body)) = text.split_once("\r\n\r\n") {
                let len = head
                    .lines()
                    .find_map(|l| {
                        l.to_ascii_lowercase()
                            .strip_prefix("content-length:")
                            .map(|v| v.trim().parse::<usize>().unwrap())
                    })
                    .unwrap_or(0);
                if body.len() >= len {
                    return body.to_string();
                }
            }
        }
    }

    impl Browser {
        fn open(url: &str) -> Browser {
            let profile =
                std::env::temp_dir().join(format!("tend-chromium-{}", std::process::id()));
            std::fs::remove_dir_all(&profile).ok();
            let child = Command::new(chromium())
                .args(["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-dev-shm-usage"])
                .arg(format!("--user-data-dir={}", profile.display()))
                .arg("--remote-debugging-port=0")
                .arg(url)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap_or_else(|e| panic!("Chromium cannot be started ({e}): install it with `apt-get install chromium`"));
            // Chromium writes the port it picked into the profile.
            let t = Instant::now();
            let port = loop {
                if let Ok(s) = std::fs::read_to_string(profile.join("DevToolsActivePort"))
                    && let Some(p) = s.lines().next().and_then(|l| l.trim().parse::<u16>().ok())
                {
                    break p;
                }
                assert!(
                    t.elapsed() < Duration::from_secs(60),
                    "Chromium did not open its DevTools port in 60 s"
                );
                std::thread::sleep(Duration::from_millis(100));
            };
            let page_path = loop {
                let list: serde_json::Value =
                    serde_json::from_str(&http_get(port, "/json/list")).unwrap_or_default();
                let page = list.as_array().into_iter().flatten().find(|t| {
                    t["type"] == "page" && t["url"].as_str().is_some_and(|u| u.starts_with(url))
                });
                if let Some(ws) = page.and_then(|p| p["webSocketDebuggerUrl"].as_str()) {
                    break ws.splitn(4, '/').nth(3).map(|p| format!("/{p}")).unwrap();
                }
                assert!(
                    t.elapsed() < Duration::from_secs(60),
                    "Chromium did not open {url}"
                );
                std::thread::sleep(Duration::from_millis(100));
            };
            use std::io::{Read as _, Write as _};
            let mut ws = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
            ws.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
            write!(
                ws,
                "GET {page_path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
                 Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
            )
            .unwrap();
            let mut head = Vec::new();
            let mut b = [0u8; 1];
            while !head.ends_with(b"\r\n\r\n") {
                ws.read_exact(&mut b).unwrap();
                head.push(b[0]);
            }
            assert!(
                String::from_utf8_lossy(&head).starts_with("HTTP/1.1 101"),
                "no WebSocket: {}",
                String::from_utf8_lossy(&head)
            );
            ws.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
            Browser {
                child,
                ws,
                profile,
                next_id: 0,
            }
        }

        fn send(&mut self, text: &str) {
            use std::io::Write as _;
            let p = text.as_bytes();
            let mut f = vec![0x81u8];
            match p.len() {
                n if n < 126 => f.push(0x80 | n as u8),
                n if n < 65536 => {
                    f.push(0x80 | 126);
                    f.extend_from_slice(&(n as u16).to_be_bytes());
                }
                n => {
                    f.push(0x80 | 127);
                    f.extend_from_slice(&(n as u64).to_be_bytes());
                }
            }
            let mask = [0x5a, 0x17, 0xc3, 0x3e];
            f.extend_from_slice(&mask);
            f.extend(p.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
            self.ws.write_all(&f).unwrap();
        }

        /// The next whole text message.
        fn recv(&mut self) -> String {
            use std::io::Read as _;
            let mut msg = Vec::new();
            loop {
                let mut h = [0u8; 2];
                self.ws.read_exact(&mut h).unwrap();
                let len = match h[1] & 0x7f {
                    126 => {
                        let mut l = [0u8; 2];
                        self.ws.read_exact(&mut l).unwrap();
                        u64::from(u16::from_be_bytes(l))
                    }
                    127 => {
                        let mut l = [0u8; 8];
                        self.ws.read_exact(&mut l).unwrap();
                        u64::from_be_bytes(l)
                    }
                    n => u64::from(n),
                };
                let mut payload = vec![0u8; len as usize];
                self.ws.read_exact(&mut payload).unwrap();
                msg.extend_from_slice(&payload);
                if h[0] & 0x80 != 0 {
                    return String::from_utf8(msg).unwrap();
                }
            }
        }

        /// The page's DOM now (`document.documentElement.outerHTML`).
        fn dom(&mut self) -> String {
            self.next_id += 1;
            let id = self.next_id;
            let req = serde_json::json!({
                "id": id,
                "method": "Runtime.evaluate",
                "params": { "expression": "document.documentElement.outerHTML", "returnByValue": true }
            });
            self.send(&req.to_string());
            loop {
                let m: serde_json::Value = serde_json::from_str(&self.recv()).unwrap();
                if m["id"] == id {
                    return m["result"]["result"]["value"]
                        .as_str()
                        .unwrap_or_default()
                        .to_string();
                }
            }
        }

        /// Waits until `ok(dom)` holds; the DOM then. Fails with the last DOM after `limit`.
        fn wait_for(&mut self, limit: Duration, what: &str, ok: impl Fn(&str) -> bool) -> String {
            let t = Instant::now();
            loop {
                let dom = self.dom();
                if ok(&dom) {
                    return dom;
                }
                assert!(
                    t.elapsed() < limit,
                    "the page did not show {what} within {limit:?}:\n{dom}"
                );
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }

    impl Drop for Browser {
        fn drop(&mut self) {
            self.child.kill().ok();
            self.child.wait().ok();
            std::fs::remove_dir_all(&self.profile).ok();
        }
    }

    /// Text of the element with `id` in a dumped DOM (up to its closing tag).
    fn text_of<'a>(dom: &'a str, id: &str) -> &'a str {
        let at = dom
            .find(&format!("id=\"{id}\""))
            .unwrap_or_else(|| panic!("no #{id} in the page"));
        let start = at + dom[at..].find('>').unwrap() + 1;
        let end = start + dom[start..].find("</").unwrap();
        &dom[start..end]
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn headless_chromium_shows_the_state_the_program_and_the_events_and_updates_live() {
        let hub = Hub::new("cell-7", Vec::new());
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("http://{}/", listener.local_addr().unwrap());
        let h = hub.clone();
        tokio::spawn(async move {
            serve_on(listener, h, &ServeConfig::default(), std::future::pending()).await
        });

        let held = MachineFields {
            program: Some("O1234".into()),
            controller_mode: Some("AUTOMATIC".into()),
            ..Default::default()
        };
        hub.publish(event(1, Execution::Unavailable, Execution::FeedHold, held));
        tokio::task::spawn_blocking(move || {
            let mut b = Browser::open(&url);
            let dom = b.wait_for(
                Duration::from_secs(30),
                "FEED_HOLD and a live stream",
                |d| d.contains("id=\"state\">FEED_HOLD<") && text_of(d, "conn") == "live",
            );
            assert_eq!(text_of(&dom, "field-program"), "O1234");
            assert_eq!(text_of(&dom, "field-mode"), "AUTOMATIC");
            assert_eq!(text_of(&dom, "cell"), "cell-7");
            assert_eq!(text_of(&dom, "controller"), "not settled yet");
            assert!(
                dom.contains("class=\"state hold\""),
                "feed hold is drawn as a hold state"
            );
            let evs = text_of(&dom, "events");
            assert!(
                evs.contains("#1")
                    && evs.contains("UNAVAILABLE → FEED_HOLD")
                    && evs.contains("O1234"),
                "{evs}"
            );

            // New events while the page is open, one with screen text that looks like markup.
            // The event list is only fed by SSE (the 5 s /status poll does not add events).
            let alarm = MachineFields {
                program: Some("O1234".into()),
                alarms: vec![Alarm {
                    code: Some("1010".into()),
                    text: "<b id=\"injected\">OVERLOAD</b>".into(),
                }],
                ..Default::default()
            };
            hub.publish(event(2, Execution::FeedHold, Execution::Alarm, alarm));
            let dom = b.wait_for(
                Duration::from_secs(4),
                "the ALARM event pushed over SSE",
                |d| d.contains("id=\"state\">ALARM<") && d.contains("FEED_HOLD → ALARM"),
            );
            assert!(dom.contains("class=\"state bad\""));
            assert!(
                !dom.contains("<b id=\"injected\">"),
                "screen text was parsed as HTML"
            );
            assert!(
                dom.contains("&lt;b id=\"injected\"&gt;OVERLOAD&lt;/b&gt;"),
                "{dom}"
            );
            hub.publish(event(
                3,
                Execution::Alarm,
                Execution::Unknown,
                MachineFields::default(),
            ));
            let dom = b.wait_for(
                Duration::from_secs(4),
                "the UNKNOWN event pushed over SSE",
                |d| d.contains("id=\"state\">UNKNOWN<") && d.contains("ALARM → UNKNOWN"),
            );
            assert!(
                dom.contains("class=\"state unsure\""),
                "UNKNOWN is drawn apart from good states"
            );
            assert!(text_of(&dom, "state-note").contains("Not a machine state"));

            // An auto cell settles on a family: the page says so by its next /status poll (5 s).
            hub.set_controller("fanuc");
            let dom = b.wait_for(
                Duration::from_secs(8),
                "the settled controller family",
                |d| text_of(d, "controller") == "fanuc",
            );
            assert_eq!(text_of(&dom, "cell"), "cell-7");
            let evs = &dom[dom.find("id=\"events\"").unwrap()..];
            assert!(
                evs.find("#3").unwrap() < evs.find("#2").unwrap(),
                "newest event first: {evs}"
            );
        })
        .await
        .unwrap();
    }
}
