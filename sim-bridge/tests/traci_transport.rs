//! Transport errors against a fake TraCI server on loopback (no SUMO needed).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::thread;
use std::time::{Duration, Instant};

use sim_bridge::traci::{Client, Error, Problem};

/// A server that accepts one connection, reads one request and then runs `reply`.
fn fake_server(reply: impl FnOnce(&mut TcpStream) + Send + 'static) -> std::net::SocketAddr {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    thread::spawn(move || {
        let (mut stream, _) = listener.accept().unwrap();
        let mut len = [0u8; 4];
        stream.read_exact(&mut len).unwrap();
        let mut request = vec![0u8; i32::from_be_bytes(len) as usize - 4];
        stream.read_exact(&mut request).unwrap();
        reply(&mut stream);
    });
    addr
}

#[test]
fn a_silent_server_times_out_and_the_client_is_then_closed() {
    let addr = fake_server(|_| thread::sleep(Duration::from_secs(3)));
    let mut client = Client::connect(addr, Duration::from_millis(200)).unwrap();
    let start = Instant::now();
    match client.version() {
        Err(Error::Timeout(t)) => assert_eq!(t, Duration::from_millis(200)),
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert!(start.elapsed() < Duration::from_secs(2));
    assert!(matches!(client.version(), Err(Error::Closed)));
}

#[test]
fn a_reply_cut_short_by_a_closed_socket_is_an_io_error() {
    let addr = fake_server(|s| {
        // Announces 100 bytes, sends 5, hangs up.
        s.write_all(&[0, 0, 0, 100, 7, 0, 0, 0, 0]).unwrap();
    });
    let mut client = Client::connect(addr, Duration::from_secs(5)).unwrap();
    match client.version() {
        Err(Error::Io(e)) => assert_eq!(e.kind(), std::io::ErrorKind::UnexpectedEof),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

#[test]
fn an_impossible_message_length_is_a_decode_error() {
    let addr = fake_server(|s| s.write_all(&[0xff, 0xff, 0xff, 0xf0]).unwrap());
    let mut client = Client::connect(addr, Duration::from_secs(5)).unwrap();
    match client.version() {
        Err(Error::Decode(e)) => {
            assert_eq!(e.what, "message length");
            assert_eq!(e.problem, Problem::BadLength(-16));
        }
        other => panic!("expected a decode error, got {other:?}"),
    }
}

#[test]
fn a_well_framed_but_wrong_reply_is_a_decode_error_naming_the_field() {
    // Status for command 0x00 is fine, then the version response claims id 0x05.
    let addr = fake_server(|s| {
        let body = [7, 0, 0, 0, 0, 0, 0, 6, 5, 0, 0, 0, 22];
        let mut msg = ((body.len() + 4) as i32).to_be_bytes().to_vec();
        msg.extend(body);
        s.write_all(&msg).unwrap();
    });
    let mut client = Client::connect(addr, Duration::from_secs(5)).unwrap();
    match client.version() {
        Err(Error::Decode(e)) => {
            assert_eq!(e.what, "response id");
            assert_eq!(e.offset, 8);
            assert_eq!(
                e.problem,
                Problem::UnexpectedCommand {
                    expected: 0,
                    found: 5
                }
            );
        }
        other => panic!("expected a decode error, got {other:?}"),
    }
}
