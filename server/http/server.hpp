#pragma once
/// The HTTP(S) server around the API: Boost.Beast over Boost.Asio with C++20 coroutines, one
/// io_context run by a pool of threads (one per core), a strand per connection, keep-alive,
/// heavy requests (ServerOptions::offload: a unit's check, which may search its probable causes
/// for ~1 s) handed to a separate pool of worker threads with a bounded queue so that they never
/// hold an I/O thread,
/// read and write timeouts, a body limit, a cap on open connections, a screen that refuses a
/// request on its header before its body is read, and a graceful stop: the acceptor closes, idle
/// connections are closed, requests in flight are answered (with `Connection: close`), then
/// Run() returns.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "server/api/http_types.hpp"

namespace epsqc::http_server {

struct ServerOptions {
  std::string address = "127.0.0.1";
  unsigned short port = 8080;                      ///< 0: any free port (see Server::port())
  int threads = 0;                                 ///< 0: one per hardware thread
  std::chrono::milliseconds read_timeout{30000};   ///< a whole request, or idle keep-alive
  std::chrono::milliseconds write_timeout{30000};  ///< a whole response
  std::size_t body_limit = 32u * 1024 * 1024;      ///< [bytes] larger: 413 and close
  std::optional<std::string> tls_cert, tls_key;    ///< PEM files; both or none
  /// Requests for which this returns true run on the worker pool, not on an I/O thread (the
  /// connection's coroutine waits without holding its thread). Empty: every request inline.
  std::function<bool(const api::Request&)> offload;
  int workers = 0;  ///< threads of the worker pool; 0: one per hardware thread
  /// Offloaded requests waiting or running at once; one more is answered 503 `busy` at once
  /// (with Retry-After), not queued: a station retries with its idempotency key.
  std::size_t max_queued = 32;
  /// An offloaded request that waited longer than this for a worker is answered 503 `busy`
  /// without running: its station has likely given up, and the queue must drain.
  std::chrono::milliseconds queue_timeout{10000};
  /// Called once a request's header is read, before its body: an answer here is sent at once
  /// and the connection closed, the body never read (a request without a valid token).
  std::function<std::optional<api::Response>(const api::Request&, const std::string& peer)> screen;
  /// Connections open at once; one more is answered 503 `busy` (Retry-After) and closed.
  int max_connections = 256;
};

/// The request handler: the API. Called on a pool thread; must not throw.
using Handler = std::function<api::Response(const api::Request&, const std::string& peer)>;
/// Receives a JSON line for server events (listening, stopping, connection errors).
using EventLog = std::function<void(const std::string& event, const std::string& detail)>;

class Server {
 public:
  /// Binds the address (throws std::runtime_error naming it if it cannot) and loads the TLS
  /// certificate and key if given (throws naming the file).
  Server(ServerOptions options, Handler handler, EventLog log);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// The port bound (useful with port 0).
  unsigned short port() const;
  bool tls() const;

  /// Serves until Stop() (or SIGINT/SIGTERM when `handle_signals`); returns after the last
  /// connection closed.
  void Run(bool handle_signals);
  /// Starts the graceful stop; safe from any thread.
  void Stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace epsqc::http_server
