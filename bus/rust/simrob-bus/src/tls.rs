//! TLS links with mutual authentication, as bus/tls.py: a certificate folder made by `simrob certs` holds
//! `ca.pem` (the run's root certificate) and, per user, `<user>.pem` and `<user>.key`. A client's
//! certificate is checked before it connects, and its `transport/link/tls` object names those files.

use std::path::{Path, PathBuf};

use x509_parser::pem::{parse_x509_pem, Pem};
use x509_parser::time::ASN1Time;

pub const CA_FILE: &str = "ca.pem";
const FIX: &str = "make the run's certificates with `simrob certs --scenario S --out DIR` and pass --tls DIR";

pub fn cert_path(folder: &Path, user: &str) -> PathBuf {
    folder.join(format!("{user}.pem"))
}

pub fn key_path(folder: &Path, user: &str) -> PathBuf {
    folder.join(format!("{user}.key"))
}

/// "FILE: user USER: PROBLEM (fix: FIX)", the message of the Python node's ScenarioError.
fn bad(path: &Path, user: &str, problem: impl AsRef<str>, fix: &str) -> String {
    format!("{}: user {user}: {} (fix: {fix})", path.display(), problem.as_ref())
}

fn read(path: &Path, user: &str, what: &str) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| bad(path, user, format!("the {what} cannot be read ({e})"), FIX))
}

fn pem(path: &Path, user: &str, bytes: &[u8]) -> Result<Pem, String> {
    parse_x509_pem(bytes).map(|(_, p)| p).map_err(|e| bad(path, user, format!("not a PEM certificate ({e})"), FIX))
}

/// Err (naming the file and the user) unless `folder` holds a certificate for `user` that the folder's CA
/// signed, valid now, with a PEM private key beside it.
pub fn check_certificate(folder: &Path, user: &str) -> Result<(), String> {
    let (ca_file, cert_file, key_file) = (folder.join(CA_FILE), cert_path(folder, user), key_path(folder, user));
    let ca_pem = pem(&ca_file, user, &read(&ca_file, user, "root certificate")?)?;
    let cert_pem = pem(&cert_file, user, &read(&cert_file, user, "certificate")?)?;
    let ca = ca_pem.parse_x509().map_err(|e| bad(&ca_file, user, format!("not a PEM certificate ({e})"), FIX))?;
    let cert = cert_pem.parse_x509().map_err(|e| bad(&cert_file, user, format!("not a PEM certificate ({e})"), FIX))?;
    let names: Vec<&str> = cert.subject().iter_common_name().filter_map(|a| a.as_str().ok()).collect();
    if names != [user] {
        let holder = if names.is_empty() { "nobody".to_string() } else { names.join(", ") };
        return Err(bad(&cert_file, user, format!("the certificate is for {holder}, not for {user}"),
                       &format!("use {user}'s own certificate; {FIX}")));
    }
    cert.verify_signature(Some(ca.public_key())).map_err(|e| bad(&cert_file, user, format!(
        "not signed by the run's CA in {} ({e})", ca_file.display()),
        &format!("take the certificate and {CA_FILE} from the same `simrob certs` folder")))?;
    let now = ASN1Time::now();
    for (path, c) in [(&cert_file, &cert), (&ca_file, &ca)] {
        let validity = c.validity();
        if now > validity.not_after {
            return Err(bad(path, user, format!("the certificate expired at {} UTC", validity.not_after),
                           &format!("make new ones: {FIX}")));
        }
        if now < validity.not_before {
            return Err(bad(path, user, format!("the certificate is valid only from {} UTC", validity.not_before),
                           "check the clock"));
        }
    }
    let key = read(&key_file, user, "private key")?;
    match parse_x509_pem(&key) {
        Ok((_, p)) if p.label.ends_with("PRIVATE KEY") => Ok(()),
        _ => Err(bad(&key_file, user, "not an unencrypted PEM private key", FIX)),
    }
}

/// A client's `transport/link/tls` object as JSON (its certificate checked first): it shows its own
/// certificate (mTLS) and checks the router's name.
pub fn client_link_json(folder: &Path, user: &str) -> Result<String, String> {
    check_certificate(folder, user)?;
    let absolute = |p: PathBuf| std::fs::canonicalize(&p).unwrap_or(p).display().to_string();
    let q = |s: String| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
    Ok(format!(r#"{{"root_ca_certificate": {}, "enable_mtls": true, "connect_certificate": {}, "connect_private_key": {}, "verify_name_on_connect": true}}"#,
               q(absolute(folder.join(CA_FILE))), q(absolute(cert_path(folder, user))), q(absolute(key_path(folder, user)))))
}

/// With --tls the endpoint must be a tls/ one (a tcp/ link would carry the run in clear).
pub fn require_tls_endpoint(endpoint: &str) -> Result<(), String> {
    if endpoint.starts_with("tls/") {
        return Ok(());
    }
    let rest = endpoint.split_once('/').map_or(endpoint, |(_, r)| r);
    Err(format!("--connect: {endpoint}: with --tls every endpoint must be tls/HOST:PORT (fix: write tls/{rest})"))
}
