//! tend's status sinks and the Dobot CR adapter.
//!
//! - [`dashboard`]: the client for the dashboard port (29999) — framing, typed replies and errors,
//!   timeouts, reconnection with backoff, health — and the allow-list that keeps motion out.
//! - [`feedback`]: the 1440-byte real-time packets of port 30004, V3 and V4 layouts, with
//!   resynchronisation on the TestValue.
//! - [`sink`]: the [`StatusSink`] trait and its implementations: the Dobot sink, which writes
//!   tend's machine state where the cell's robot program reads it, and the supervisor's sinks — an
//!   MTConnect SHDR adapter ([`ShdrSink`]), MQTT ([`MqttSink`]) and HTTP webhooks ([`WebhookSink`]).
//! - [`sim`]: a controller simulator for tests, benches and dry runs, with fault injection.
//!
//! tend reports state; it never sends arm motion.

#![warn(missing_docs)]

mod backoff;
pub mod dashboard;
pub mod feedback;
mod firmware;
pub mod sim;
pub mod sink;

pub use backoff::Backoff;

/// Installs rustls' ring crypto provider as the process default unless one is installed: every
/// reqwest client of tend (webhooks here, HTTP cameras in the skill) needs one, since the
/// workspace builds reqwest without a provider of its own.
pub fn ensure_tls_provider() {
    if rustls::crypto::CryptoProvider::get_default().is_none() {
        // rustls deprecates ring's provider for lacking post-quantum key exchange; the
        // alternative, aws-lc, is a C build tend avoids. Err only when another provider got
        // installed meanwhile, which serves as well.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        provider.install_default().ok();
    }
}
pub use dashboard::client::{ClientConfig, DashboardClient, Health, Link};
pub use dashboard::error::DashboardError;
pub use dashboard::robot_mode::RobotMode;
pub use feedback::packet::FeedbackPacket;
pub use feedback::reader::{FeedbackConfig, FeedbackReader};
pub use firmware::{Firmware, ParseFirmwareError};
pub use sink::config::{ConfigErrors, DobotConfig, Mapping, MqttConfig, ShdrConfig, WebhookConfig};
pub use sink::dobot::DobotSink;
pub use sink::mqtt::MqttSink;
pub use sink::shdr::ShdrSink;
pub use sink::webhook::WebhookSink;
pub use sink::{SinkError, SinkStartError, SinkStatus, StatusSink};
