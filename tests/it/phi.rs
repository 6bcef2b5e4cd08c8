//! No patient data in logs: a real server and a real gateway, both at
//! RUST_LOG=debug, stream a session of patient `PT-SENTINEL-7f3a`
//! labelled `Jane Doe`; neither string appears in anything they print.

use std::io::Read;
use std::process::{Command, Stdio};

const PATIENT: &str = "PT-SENTINEL-7f3a";
const LABEL: &str = "Jane Doe";

#[test]
fn neither_the_patient_id_nor_the_label_reaches_any_log() {
    use std::io::{BufRead, BufReader};
    let dir = std::env::temp_dir().join(format!("gaitq-phi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("phi.db");
    let _ = std::fs::remove_file(&db);
    let mut server = crate::process::command()
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--log-key",
            "phi-test-key",
        ])
        .arg("--database")
        .arg(format!("sqlite://{}", db.display()))
        .env("RUST_LOG", "debug")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(server.stderr.take().unwrap());
    let mut server_log = String::new();
    let port = loop {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap() == 0 {
            panic!("the server did not come up: {server_log}");
        }
        server_log.push_str(&line);
        if line.contains("gaitq serving") {
            let at = line.find("127.0.0.1:").expect("the address") + "127.0.0.1:".len();
            break line[at..]
                .chars()
                .take_while(char::is_ascii_digit)
                .collect::<String>();
        }
    };
    // The rest of the server's stderr, read while the gateway runs.
    let reader = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = err.read_to_string(&mut rest);
        rest
    });
    let replay = crate::process::command()
        .args(["replay", "--server", &format!("http://127.0.0.1:{port}")])
        .args([
            "--patient",
            PATIENT,
            "--label",
            LABEL,
            "--npose-seconds",
            "2",
        ])
        .arg(common::offline::data("synthetic/gait_noisefree.csv"))
        .env("RUST_LOG", "debug")
        .output()
        .unwrap();
    let client_out = format!(
        "{}{}",
        String::from_utf8_lossy(&replay.stdout),
        String::from_utf8_lossy(&replay.stderr)
    );
    assert!(replay.status.success(), "{client_out}");
    assert!(client_out.contains("frames accepted 720"), "{client_out}");
    let killed = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = server.wait().unwrap();
    server_log.push_str(&reader.join().unwrap());
    let mut out = String::new();
    server
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    server_log.push_str(&out);
    assert!(status.success(), "{server_log}");
    // It did log, at debug level, about this very session.
    assert!(server_log.contains("DEBUG"), "no debug lines");
    assert!(server_log.contains("session saved"), "{server_log}");
    assert!(
        server_log.contains("patient_ref"),
        "the keyed reference is logged"
    );
    for text in [&server_log, &client_out] {
        for secret in [PATIENT, LABEL, "Jane"] {
            assert!(!text.contains(secret), "`{secret}` appears in:\n{text}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
