//! `forge_probe ENDPOINT USER PASSWORD KEY OWNER PUTS`: logs in as USER and puts PUTS envelopes on KEY
//! that claim OWNER and carry {"count": -1}, with Zenoh's Rust client: what another role's program could
//! try. Prints the number of puts made; exits 1 when it cannot connect.

use simrob_wire::codec::{Envelope, Value};
use zenoh::Wait;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [endpoint, user, password, key, owner, puts] = args.as_slice() else {
        eprintln!("usage: forge_probe ENDPOINT USER PASSWORD KEY OWNER PUTS");
        std::process::exit(2);
    };
    let puts: u64 = puts.parse().expect("PUTS is a count");
    let config = format!(r#"{{"mode": "client", "connect": {{"endpoints": ["{endpoint}"]}},
        "scouting": {{"multicast": {{"enabled": false}}, "gossip": {{"enabled": false}}}},
        "transport": {{"auth": {{"usrpwd": {{"user": "{user}", "password": "{password}"}}}}}}}}"#);
    let session = match zenoh::open(zenoh::Config::from_json5(&config).expect("a valid config")).wait() {
        Ok(session) => session,
        Err(e) => {
            eprintln!("forge_probe: cannot connect to {endpoint} as {user} ({e})");
            std::process::exit(1);
        }
    };
    for seq in 1..=puts {
        let v = Value::map([("count", Value::int(-1))]);
        let payload = Envelope { tick: seq % 400, owner: owner.clone(), seq: seq % 400 + 1, v }.encode().expect("encodable");
        session.put(key.as_str(), payload).wait().expect("put");
    }
    session.close().wait().ok();
    println!("{puts}");
}
