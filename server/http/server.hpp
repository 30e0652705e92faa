#pragma once
/// The HTTP(S) server around the API: Boost.Beast over Boost.Asio with C++20 coroutines, one
/// io_context run by a pool of threads (one per core), a strand per connection, keep-alive,
/// heavy requests (ServerOptions::offload: a unit's check, which may search its probable causes
/// for ~1 s) handed to a separate pool of worker threads with a bounded queue so that they never
/// hold an I/O thread,
/// read and write timeouts, a body limit, a cap on open connections (idle ones shed first), a
/// screen that refuses a request on its header before its body is read (then a graceful close
/// that drains the body still coming), and a graceful stop: the acceptor closes, idle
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
  /// (with `Connection: close`) and the body never parsed (a request without a valid token).
  /// Such an answer, like a 413 on Content-Length or a 400, is followed by a graceful close:
  /// the sending side is shut down (over TLS after a close_notify), and what the client still
  /// sends is read and dropped for up to 2 s and 4 MiB, so that a client still sending its
  /// body reads the answer instead of a TCP reset.
  std::function<std::optional<api::Response>(const api::Request&, const std::string& peer)> screen;
  /// Connections open at once. One more closes the connection idle longest to make room
  /// (one that has begun no request: new, between two keep-alive requests, its header only in
  /// part, or closing after a refusal); only when every open connection is busy with a request
  /// (read past its header, handled or answered) is the new one answered 503 `busy`
  /// (Retry-After) and closed.
  int max_connections = 256;
  /// Told of each connection over max_connections: `shed` when an idle one was closed to make
  /// room for it, false when it was refused. Called on the acceptor's strand; may be empty.
  std::function<void(bool shed)> at_connection_limit;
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
