//! The YARP name server client: where ports live.
//!
//! One TCP connection per command, as YARP's `NameClient`: the client writes
//! `NAME_SERVER <command>\n` and reads text lines up to `*** end of message` (or the end of the
//! stream). The server is found as YARP finds it ([`NameServer::locate`]).

use std::fmt;
use std::io::{Read, Write};
use std::net::{IpAddr, SocketAddr, TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::YarpError;

/// The longest a name server reply may be (a `list` of a large network fits easily).
const MAX_REPLY_BYTES: usize = 4 << 20;

/// Where a registered port accepts connections.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contact {
    /// The port name (`/icub/cam/left`).
    pub name: String,
    /// Host address.
    pub host: String,
    /// TCP port number.
    pub port: u16,
    /// The carrier the port is registered with (`tcp`; `mcast` for the fallback entry).
    pub carrier: String,
}

impl Contact {
    /// The socket address to connect to.
    ///
    /// # Errors
    /// [`YarpError::NameServer`] when the host does not resolve.
    pub fn socket_addr(&self) -> Result<SocketAddr, YarpError> {
        (self.host.as_str(), self.port)
            .to_socket_addrs()
            .map_err(|e| YarpError::NameServer(format!("{}: host {}: {e}", self.name, self.host)))?
            .next()
            .ok_or_else(|| {
                YarpError::NameServer(format!("{}: host {} has no address", self.name, self.host))
            })
    }

    /// Parses a `registration name /x ip H port P type C` line.
    fn parse(line: &str) -> Option<Self> {
        let words: Vec<&str> = line.split_whitespace().collect();
        let value = |key: &str| {
            words
                .iter()
                .position(|w| *w == key)
                .and_then(|i| words.get(i + 1))
                .copied()
        };
        if words.first() != Some(&"registration") {
            return None;
        }
        Some(Self {
            name: value("name")?.to_owned(),
            host: value("ip")?.to_owned(),
            port: value("port")?.parse().ok()?,
            carrier: value("type").unwrap_or("tcp").to_owned(),
        })
    }
}

impl fmt::Display for Contact {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} at {}://{}:{}",
            self.name, self.carrier, self.host, self.port
        )
    }
}

/// A client of one YARP name server (`yarpserver`).
#[derive(Debug, Clone)]
pub struct NameServer {
    addr: SocketAddr,
    timeout: Duration,
}

impl NameServer {
    /// The name server at `addr`.
    pub fn at(addr: SocketAddr) -> Self {
        Self {
            addr,
            timeout: Duration::from_secs(3),
        }
    }

    /// The name server given as `host:port`, or, for `None`, the one the YARP configuration
    /// names (see [`NameServer::from_config`]).
    ///
    /// # Errors
    /// [`YarpError::NoNameServer`] when the address is malformed or no configuration names a
    /// server.
    pub fn locate(given: Option<&str>) -> Result<Self, YarpError> {
        match given {
            Some(text) => {
                let addr = text
                    .to_socket_addrs()
                    .map_err(|e| {
                        YarpError::NoNameServer(format!("{text:?} is not host:port ({e})"))
                    })?
                    .next()
                    .ok_or_else(|| YarpError::NoNameServer(format!("{text:?} has no address")))?;
                Ok(Self::at(addr))
            }
            None => Self::from_config(|k| std::env::var(k).ok()),
        }
    }

    /// The name server written in `yarp.conf`, looked for as YARP does: in
    /// `$YARP_CONFIG_HOME`, else `$XDG_CONFIG_HOME/yarp`, else `$HOME/.config/yarp`. The file
    /// holds `host port [yarp]` on its first line.
    ///
    /// # Errors
    /// [`YarpError::NoNameServer`] naming the files looked at, or the bad line.
    pub fn from_config(env: impl Fn(&str) -> Option<String>) -> Result<Self, YarpError> {
        let file = config_file(&env).ok_or_else(|| {
            YarpError::NoNameServer(
                "neither YARP_CONFIG_HOME, XDG_CONFIG_HOME nor HOME is set".into(),
            )
        })?;
        let text = std::fs::read_to_string(&file).map_err(|e| {
            YarpError::NoNameServer(format!(
                "cannot read {}: {e} (run `yarp conf HOST PORT`, or give the server as host:port)",
                file.display()
            ))
        })?;
        Self::parse_config(&text, &file)
    }

    fn parse_config(text: &str, file: &Path) -> Result<Self, YarpError> {
        let line = text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with('#'))
            .ok_or_else(|| YarpError::NoNameServer(format!("{} is empty", file.display())))?;
        let mut words = line.split_whitespace();
        let bad = || {
            YarpError::NoNameServer(format!(
                "{}: {line:?} is not `host port [yarp]`",
                file.display()
            ))
        };
        let host = words.next().ok_or_else(bad)?;
        let port: u16 = words.next().and_then(|p| p.parse().ok()).ok_or_else(bad)?;
        let ip: IpAddr = match host.parse() {
            Ok(ip) => ip,
            Err(_) => (host, port)
                .to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next())
                .map(|a| a.ip())
                .ok_or_else(bad)?,
        };
        Ok(Self::at(SocketAddr::new(ip, port)))
    }

    /// The server's address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Sends one command and returns the reply's lines (without the end marker).
    ///
    /// # Errors
    /// [`YarpError::Io`] when the server cannot be reached or does not answer in time.
    pub fn command(&self, command: &str) -> Result<Vec<String>, YarpError> {
        let (lines, _) = self.command_from(command)?;
        Ok(lines)
    }

    /// As [`NameServer::command`], also giving the local address the server was reached from.
    fn command_from(&self, command: &str) -> Result<(Vec<String>, IpAddr), YarpError> {
        let context = || format!("name server {} ({})", self.addr, command.trim());
        // yarpserver takes one pending connection at a time: retry a refused one briefly.
        let mut tries = 0;
        let mut stream = loop {
            match TcpStream::connect_timeout(&self.addr, self.timeout) {
                Ok(s) => break s,
                Err(e) if tries < 4 && e.kind() == std::io::ErrorKind::ConnectionRefused => {
                    tries += 1;
                    std::thread::sleep(Duration::from_millis(50 * tries));
                }
                Err(e) => return Err(YarpError::io(context(), e)),
            }
        };
        let local = stream
            .local_addr()
            .map_err(|e| YarpError::io(context(), e))?
            .ip();
        stream
            .set_read_timeout(Some(self.timeout))
            .and_then(|()| stream.set_write_timeout(Some(self.timeout)))
            .map_err(|e| YarpError::io(context(), e))?;
        let _ = stream.set_nodelay(true);
        stream
            .write_all(format!("NAME_SERVER {command}\n").as_bytes())
            .map_err(|e| YarpError::io(context(), e))?;
        let mut reply = Vec::new();
        let mut chunk = [0u8; 4096];
        loop {
            let n = match stream.read(&mut chunk) {
                Ok(n) => n,
                Err(e) if reply.is_empty() => return Err(YarpError::io(context(), e)),
                // A reply without the end marker (`announce` answers `[ok]`) ends by timeout.
                Err(_) => 0,
            };
            if n == 0 {
                break;
            }
            reply.extend_from_slice(&chunk[..n]);
            if reply.len() > MAX_REPLY_BYTES {
                return Err(YarpError::NameServer(format!(
                    "{}: reply over {MAX_REPLY_BYTES} bytes",
                    context()
                )));
            }
            if contains(&reply, b"*** end of message") || reply.starts_with(b"[ok]") {
                break;
            }
        }
        let text = String::from_utf8_lossy(&reply);
        let lines = text
            .lines()
            .map(|l| l.trim_end_matches('\r').to_owned())
            .filter(|l| !l.is_empty() && !l.starts_with("*** end of message"))
            .collect();
        Ok((lines, local))
    }

    /// Where the port `name` is, or `None` when it is not registered.
    ///
    /// # Errors
    /// As [`NameServer::command`].
    pub fn query(&self, name: &str) -> Result<Option<Contact>, YarpError> {
        Ok(self
            .command(&format!("query {name}"))?
            .iter()
            .find_map(|l| Contact::parse(l)))
    }

    /// Where the port `name` is.
    ///
    /// # Errors
    /// [`YarpError::UnknownPort`] when it is not registered; else as [`NameServer::command`].
    pub fn resolve(&self, name: &str) -> Result<Contact, YarpError> {
        self.query(name)?
            .ok_or_else(|| YarpError::UnknownPort(name.to_owned()))
    }

    /// The local address this machine reaches the name server from: the host other
    /// programs reach this machine's ports at (`YARP_IP` overrides it, as in YARP).
    ///
    /// # Errors
    /// As [`NameServer::command`].
    pub fn local_host(&self) -> Result<String, YarpError> {
        if let Ok(ip) = std::env::var("YARP_IP")
            && !ip.trim().is_empty()
        {
            return Ok(ip.trim().to_owned());
        }
        let (_, local) = self.command_from("query /root")?;
        Ok(local.to_string())
    }

    /// Registers `name` as a tcp port at `host:port`, with the carriers it offers and accepts
    /// and this process's id, as YARP ports do.
    ///
    /// # Errors
    /// [`YarpError::NameServer`] when the server refuses (its reply is given).
    pub fn register(&self, name: &str, host: &str, port: u16) -> Result<Contact, YarpError> {
        let lines = self.command(&format!("register {name} tcp {host} {port}"))?;
        let contact = lines
            .iter()
            .find_map(|l| Contact::parse(l))
            .ok_or_else(|| YarpError::NameServer(format!("register {name}: {lines:?}")))?;
        let carriers = "tcp fast_tcp text text_ack";
        for property in [
            format!("offers {carriers}"),
            format!("accepts {carriers}"),
            format!("process {}", std::process::id()),
        ] {
            self.command(&format!("set {name} {property}"))?;
        }
        Ok(contact)
    }

    /// Removes the registration of `name`.
    ///
    /// # Errors
    /// As [`NameServer::command`].
    pub fn unregister(&self, name: &str) -> Result<(), YarpError> {
        self.command(&format!("unregister {name}")).map(drop)
    }

    /// Every registered port.
    ///
    /// # Errors
    /// As [`NameServer::command`].
    pub fn list(&self) -> Result<Vec<Contact>, YarpError> {
        Ok(self
            .command("list")?
            .iter()
            .filter_map(|l| Contact::parse(l))
            .collect())
    }
}

fn contains(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

fn config_file(env: &impl Fn(&str) -> Option<String>) -> Option<PathBuf> {
    let set = |k: &str| env(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    set("YARP_CONFIG_HOME")
        .or_else(|| set("XDG_CONFIG_HOME").map(|d| d.join("yarp")))
        .or_else(|| set("HOME").map(|d| d.join(".config").join("yarp")))
        .map(|dir| dir.join("yarp.conf"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registration_lines_parse() {
        let c = Contact::parse("registration name /r ip 127.0.0.1 port 10002 type tcp").unwrap();
        assert_eq!(
            (c.name.as_str(), c.host.as_str(), c.port),
            ("/r", "127.0.0.1", 10002)
        );
        assert!(Contact::parse("port /r property offers = tcp").is_none());
    }

    #[test]
    fn the_config_is_found_as_yarp_finds_it() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("yarp.conf"), "127.0.0.1 10123 yarp\n").unwrap();
        let home = dir.path().to_str().unwrap().to_owned();
        let ns =
            NameServer::from_config(|k| (k == "YARP_CONFIG_HOME").then(|| home.clone())).unwrap();
        assert_eq!(ns.addr(), "127.0.0.1:10123".parse().unwrap());
        let missing = NameServer::from_config(|k| (k == "HOME").then(|| "/nonexistent".into()));
        assert!(
            missing
                .unwrap_err()
                .to_string()
                .contains("/nonexistent/.config/yarp/yarp.conf")
        );
        std::fs::write(dir.path().join("yarp.conf"), "localhost port\n").unwrap();
        let bad = NameServer::from_config(|k| (k == "YARP_CONFIG_HOME").then(|| home.clone()));
        assert!(bad.unwrap_err().to_string().contains("not `host port"));
    }

    #[test]
    fn a_given_server_must_be_host_and_port() {
        assert!(NameServer::locate(Some("127.0.0.1:10000")).is_ok());
        assert!(NameServer::locate(Some("nonsense")).is_err());
    }
}
