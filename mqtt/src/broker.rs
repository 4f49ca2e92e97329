//! The broker's side: the MQTT 5 session's options (TLS, credentials, the will), and the task
//! that keeps the session up, reconnecting with a capped backoff.

use crate::config::{Config, Invalid, KEY_CREDENTIAL, PASSWORD_CREDENTIAL};
use crate::outbox::{Message, Online};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::mqttbytes::v5::{LastWill, Packet, PublishProperties};
use rumqttc::v5::{AsyncClient, ConnectionError, Event, EventLoop, MqttOptions};
use rumqttc::{Outgoing, TlsConfiguration, Transport};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

/// The first wait before connecting again after a failure; doubled after each.
pub const BACKOFF_MIN: Duration = Duration::from_millis(250);
/// The longest wait between two attempts: with the connection's own time, the bridge is
/// publishing again within 5 s of the broker's return.
pub const BACKOFF_MAX: Duration = Duration::from_secs(3);
/// How long a connection attempt may take (TCP, TLS and the CONNACK), seconds.
const CONNECT_TIMEOUT_S: u64 = 5;
/// Requests the client may queue for the session task: a few rounds of the three topics (the
/// outbox keeps what did not fit, and all of it is sent again on a new session).
const QUEUE: usize = 16;

/// The session's options from the config: the will is `offline` on the status topic, retained.
pub fn options(config: &Config) -> Result<MqttOptions, Invalid> {
    let m = &config.mqtt;
    let broker = config.broker();
    let mut o = MqttOptions::new(config.client_id(), &broker.host, broker.port);
    o.set_keep_alive(Duration::from_secs(m.keep_alive_s.into()))
        .set_clean_start(true)
        .set_connection_timeout(CONNECT_TIMEOUT_S)
        .set_last_will(LastWill::new(
            config.topic("status"),
            Online::Offline.text(),
            QoS::AtLeastOnce,
            true,
            None,
        ));
    if broker.tls {
        o.set_transport(Transport::Tls(TlsConfiguration::Rustls(tls(config)?)));
    }
    if !m.username.is_empty() {
        o.set_credentials(m.username.clone(), password(config)?.unwrap_or_default());
    }
    Ok(o)
}

/// The password: `password_file`'s first line, or the unit's credential's, or none.
fn password(config: &Config) -> Result<Option<String>, Invalid> {
    let key = "mqtt.password_file";
    let Some(path) = file_or_credential(&config.mqtt.password_file, PASSWORD_CREDENTIAL) else {
        return Ok(None);
    };
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(text.lines().next().unwrap_or("").to_owned())),
        Err(e) => Err(Invalid(format!("{key}: {}: {e}", path.display()))),
    }
}

/// `file`, or where `$CREDENTIALS_DIRECTORY` has the credential `name` (the unit's
/// `LoadCredential=`) when `file` is `""`; `None` when neither is there.
fn file_or_credential(file: &Path, name: &str) -> Option<PathBuf> {
    if !file.as_os_str().is_empty() {
        return Some(file.to_path_buf());
    }
    let path = Path::new(&std::env::var_os("CREDENTIALS_DIRECTORY")?).join(name);
    path.exists().then_some(path)
}

/// rustls' client config: the broker's certificate checked against `ca_file` (or the system's
/// store), its name or IP address against the certificate's subject alternative names; the
/// client's own certificate if there is one. TLS 1.2 and 1.3, aws-lc's ciphers (rustls' default).
fn tls(config: &Config) -> Result<Arc<rustls::ClientConfig>, Invalid> {
    let m = &config.mqtt;
    let bad = |key: &str, path: &Path, why: String| {
        Invalid(format!("mqtt.{key}: {}: {why}", path.display()))
    };
    let mut roots = rustls::RootCertStore::empty();
    if m.ca_file.as_os_str().is_empty() {
        let found = rustls_native_certs::load_native_certs();
        roots.add_parsable_certificates(found.certs);
        if roots.is_empty() {
            return Err(Invalid(format!(
                "mqtt.ca_file: \"\" takes the system's CA store, which has no certificate ({} errors)",
                found.errors.len()
            )));
        }
    } else {
        let certs = CertificateDer::pem_file_iter(&m.ca_file)
            .and_then(|c| c.collect::<Result<Vec<_>, _>>())
            .map_err(|e| bad("ca_file", &m.ca_file, e.to_string()))?;
        let (added, _) = roots.add_parsable_certificates(certs);
        if added == 0 {
            return Err(bad("ca_file", &m.ca_file, "no CA certificate in it".into()));
        }
    }
    let provider = Arc::new(rustls::crypto::aws_lc_rs::default_provider());
    let builder = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| Invalid(format!("TLS: {e}")))?
        .with_root_certificates(roots);
    let tls = if m.cert_file.as_os_str().is_empty() {
        builder.with_no_client_auth()
    } else {
        let certs = CertificateDer::pem_file_iter(&m.cert_file)
            .and_then(|c| c.collect::<Result<Vec<_>, _>>())
            .map_err(|e| bad("cert_file", &m.cert_file, e.to_string()))?;
        if certs.is_empty() {
            return Err(bad(
                "cert_file",
                &m.cert_file,
                "no certificate in it".into(),
            ));
        }
        let Some(file) = file_or_credential(&m.key_file, KEY_CREDENTIAL) else {
            return Err(Invalid(format!(
                "mqtt.key_file: \"\" and no credential {KEY_CREDENTIAL} (LoadCredential={KEY_CREDENTIAL}:…) for cert_file's key"
            )));
        };
        let key = PrivateKeyDer::from_pem_file(&file)
            .map_err(|e| bad("key_file", &file, e.to_string()))?;
        builder
            .with_client_auth_cert(certs, key)
            .map_err(|e| bad("key_file", &file, e.to_string()))?
    };
    Ok(Arc::new(tls))
}

/// What the session task tells the bridge.
#[derive(Debug)]
pub enum Session {
    /// A new session: the broker took the connection (CONNACK).
    Up,
    /// The connection failed or was lost, and why; the task tries again after its backoff.
    Down(String),
    /// The clean disconnect went out: the task has ended.
    Closed,
}

/// Starts the session: the client to publish with, and the events of the task that drives it.
pub fn start(options: MqttOptions) -> (AsyncClient, mpsc::Receiver<Session>) {
    let (client, events) = AsyncClient::new(options, QUEUE);
    let (tx, rx) = mpsc::channel(4);
    tokio::spawn(drive(events, tx));
    (client, rx)
}

/// Polls the event loop for as long as the bridge listens: every failure is told and waited
/// out (doubling from [`BACKOFF_MIN`] to [`BACKOFF_MAX`]), so that a broker that refuses is
/// never hammered; a session that came up starts the backoff afresh.
async fn drive(mut events: EventLoop, tx: mpsc::Sender<Session>) {
    let mut backoff = BACKOFF_MIN;
    loop {
        let told = match events.poll().await {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                backoff = BACKOFF_MIN;
                tx.send(Session::Up).await
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) => {
                let _ = tx.send(Session::Closed).await;
                return;
            }
            Ok(_) => Ok(()),
            Err(ConnectionError::RequestsDone) => return,
            Err(e) => {
                let told = tx.send(Session::Down(why(&e))).await;
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(BACKOFF_MAX);
                told
            }
        };
        if told.is_err() {
            return; // the bridge is gone
        }
    }
}

/// A connection error as a log line says it: rumqttc's text, with the broker's refusal named.
fn why(e: &ConnectionError) -> String {
    match e {
        ConnectionError::ConnectionRefused(code) => format!("the broker refused: {code:?}"),
        ConnectionError::Timeout(_) => format!("no CONNACK within {CONNECT_TIMEOUT_S} s"),
        e => e.to_string(),
    }
}

/// Hands `m` to the session task, retained at QoS 1; false if its queue is full (the outbox
/// keeps it for later).
pub fn publish(client: &AsyncClient, config: &Config, m: &Message) -> bool {
    let properties = PublishProperties {
        message_expiry_interval: m.expiry_s,
        // UTF-8 text (MQTT 5's payload format indicator).
        payload_format_indicator: Some(1),
        content_type: Some(
            if m.leaf == "status" {
                "text/plain"
            } else {
                "application/json"
            }
            .into(),
        ),
        ..PublishProperties::default()
    };
    client
        .try_publish_with_properties(
            config.topic(m.leaf),
            QoS::AtLeastOnce,
            true,
            m.payload.clone(),
            properties,
        )
        .is_ok()
}
