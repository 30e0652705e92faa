#pragma once
// A real HTTP client for the tests and tools that talk to `epsqc serve` (Boost.Beast,
// synchronous), compiled once (http_client.cpp, the epsqc_test_http library) so that no test
// file parses Beast: requests as strings, raw bytes for broken HTTP, TLS with one trusted
// certificate.

#include <chrono>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

namespace epsqc::testing {

struct Reply {
  int status = 0;
  std::string body;
  std::map<std::string, std::string> headers;
  bool keep_alive = false;  ///< whether the server keeps the connection open after it
  /// The body as JSON; a test failure (and null) if it is not JSON.
  nlohmann::json Json() const;
  /// A header's value, "" if absent; the name compared without regard to case.
  std::string Header(const std::string& name) const;
  /// The error code of an error body, "" if none.
  std::string ErrorCode() const;
};

struct RequestSpec {
  std::string method = "GET";  ///< "GET", "POST", "DELETE", ... (any token HTTP allows)
  std::string target = "/";
  std::string body;
  std::string content_type = "application/json";  ///< sent with a body or a POST
  std::string token;                              ///< Bearer token; empty: none
  std::map<std::string, std::string> headers;
};

/// One keep-alive connection to 127.0.0.1:`port`, over plain TCP or TLS. The reads and writes
/// below with a `wait` end when it has passed (they never hang a test).
class Connection {
 public:
  /// Connects; throws std::exception if nothing listens.
  explicit Connection(int port);
  /// Connects over TLS, trusting exactly the certificate in the PEM file `ca_file`; throws
  /// std::exception if the handshake fails.
  Connection(int port, const std::string& ca_file);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  /// One request and its response; throws std::exception if the connection fails.
  Reply Send(const RequestSpec& spec);
  /// Writes `bytes` as they are (a hand-made or broken request; over TLS as application
  /// data); false if the write failed (the server may have closed first, or reset the
  /// connection) or did not end within `wait`. The error, if any, in *error.
  bool WriteRaw(std::string_view bytes, std::string* error = nullptr,
                std::chrono::milliseconds wait = std::chrono::seconds(60));
  /// Ends our sending side (the server reads EOF).
  void ShutdownSend();
  /// One response within `wait`; nothing if none came (closed, reset, timed out), and then
  /// why in *error.
  std::optional<Reply> ReadReply(std::chrono::milliseconds wait, std::string* error = nullptr);
  /// Whether anything (an answer, the end) arrives within `wait`, read by none of the calls
  /// here yet. Over TLS, any record counts (a session ticket too).
  bool AwaitReadable(std::chrono::milliseconds wait);
  /// Whether the server closed the connection (a read sees EOF or a reset within `wait`).
  bool ClosedByServer(std::chrono::milliseconds wait);
  /// How the next read ends within `wait`: "eof" (the server closed cleanly: a FIN, over TLS
  /// after its close_notify), "truncated" (over TLS, a FIN without a close_notify), "reset"
  /// (a TCP reset), "timeout", "data" (the server sent more), or the error's message.
  std::string AwaitClose(std::chrono::milliseconds wait);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One request on a fresh connection.
Reply Send(int port, const RequestSpec& spec);
Reply Get(int port, const std::string& target, const std::string& token = "");
Reply Post(int port, const std::string& target, const std::string& body, const std::string& token,
           const std::string& type = "application/json");

/// One request over TLS, trusting exactly the certificate in the PEM file `ca_file`; throws
/// std::exception if the handshake or the request fails.
Reply SendTls(int port, const std::string& ca_file, const RequestSpec& spec);

}  // namespace epsqc::testing
