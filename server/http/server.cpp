#include "server/http/server.hpp"

#include <array>
#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <cstdint>
#include <list>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>
#include <vector>

#include "server/api/app.hpp"

namespace epsqc::http_server {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using boost::system::error_code;

namespace {

// After an answer sent before its request's body was read (401, 403, 404, 413, 400), the
// connection is not closed at once: closing a socket whose receive queue still holds bytes, or
// that bytes keep arriving for, makes the kernel answer with a TCP reset, and a client still
// sending its body then often never reads the answer (its write fails first, or its kernel
// drops what it had received). So the daemon ends its sending side (FIN after the answer) and
// reads and discards what still comes until the client closes, for at most kLingerTime and
// kLingerBytes: long enough for a station to finish sending a body it had begun (a pulse
// trace is ~64 KB, the body limit 32 MiB) on a LAN, short and small enough that a client that
// never stops costs a socket for 2 s and no more than 4 MiB of reading.
constexpr std::chrono::milliseconds kLingerTime{2000};
constexpr std::size_t kLingerBytes = 4u * 1024 * 1024;

// One connection as the acceptor (to shed idle ones at the cap) and the stop procedure see
// it. `state` and `idle_since` are atomics, read from the acceptor's strand; `close` is set
// and called only on the connection's strand.
struct Connection {
  enum State : int {
    kIdle,    // no request begun: before its first, between two (keep-alive), or its
              // header only part sent; or its TLS handshake. May be shed; closed at a stop.
    kBusy,    // a request being read past its header, handled or answered: never shed
    kLinger,  // closing: answered before its body was read and draining (kLingerTime), or
              // over TLS waiting for the client's close_notify. May be shed
    kShed,    // closed by the acceptor to make room: the session ends
    kClosed,  // the session ended
  };
  asio::any_io_executor executor;
  std::atomic<int> state{kIdle};
  // When it last became idle (a sequence number, not a clock): the smallest is shed first.
  // For a kept-alive connection, the moment its last answer was ready, before it was written:
  // so two connections are ordered as their clients saw their answers, whenever the session
  // itself resumes after the write.
  std::atomic<std::uint64_t> idle_since{0};
  std::function<void()> close;  // closes the socket (set by the session)

  // kBusy -> kIdle (stamped before): a plain store, since only the session leaves kBusy.
  void BecomeIdle() { state = kIdle; }
  // kIdle or kBusy -> kLinger (closing: sheddable, not closed by a stop), stamped
  // `sequence`; false if it was shed.
  bool Lingering(std::uint64_t sequence) {
    idle_since = sequence;
    int s = state;
    while (s == kIdle || s == kBusy) {
      if (state.compare_exchange_weak(s, kLinger)) return true;
    }
    return false;
  }
  // kIdle -> kBusy; false if the acceptor shed it (its header may have come just too late:
  // the same race as any keep-alive close, which a client answers by sending again).
  bool BecomeBusy() {
    int expected = kIdle;
    return state.compare_exchange_strong(expected, kBusy);
  }
};

bool Iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

// A JSON error for a request that never reached the API (too large, not HTTP).
api::Response EarlyError(http::status status, const std::string& code, const std::string& msg,
                         const std::string& field) {
  api::Request dummy;
  dummy.version(11);
  dummy.keep_alive(false);
  api::Response res = api::ErrorResponse(dummy, status, code, msg, field);
  res.keep_alive(false);
  return res;
}

}  // namespace

struct Server::Impl {
  ServerOptions options;
  Handler handler;
  EventLog log;
  asio::io_context ioc;
  // The acceptor, the signals and the stop procedure share one strand: Asio objects are not
  // safe to touch from two threads at once, and a stop may come from any thread.
  asio::strand<asio::io_context::executor_type> control{asio::make_strand(ioc)};
  tcp::acceptor acceptor{control};
  std::optional<asio::ssl::context> ssl;
  asio::signal_set signals{control};
  std::atomic<bool> stopping{false};
  std::mutex connections_mutex;
  std::list<std::weak_ptr<Connection>> connections;
  // The worker pool of offloaded requests, and how many are waiting or running on it.
  asio::thread_pool workers;
  std::atomic<std::size_t> offloaded{0};
  // Sessions running (counted at accept, released when the session ends or when it is shed).
  std::atomic<int> open_connections{0};
  // Stamps connections as they become idle: the smallest stamp has been idle longest.
  std::atomic<std::uint64_t> sequence{0};
  // Idle connections shed since the last log line, and when that was (the acceptor's strand).
  long shed_unreported = 0;
  std::chrono::steady_clock::time_point shed_logged{};

  static std::size_t WorkerCount(int n) {
    return static_cast<std::size_t>(
        n > 0 ? n : static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  }

  explicit Impl(ServerOptions o, Handler h, EventLog l)
      : options(std::move(o)),
        handler(std::move(h)),
        log(std::move(l)),
        workers(WorkerCount(options.workers)) {}

  // Answers a request: inline on this I/O thread, or (offload) on the worker pool while the
  // connection's coroutine is suspended, so a ~1 s check never blocks the other connections
  // served by this thread. The queue is bounded by max_queued (then 503 at once) and by
  // queue_timeout (a request that waited longer is answered 503 without running).
  asio::awaitable<api::Response> Answer(const api::Request& request, const std::string& peer) {
    if (!options.offload || !options.offload(request)) co_return handler(request, peer);
    if (offloaded.fetch_add(1) >= options.max_queued) {
      offloaded.fetch_sub(1);
      log("busy", "offloaded requests at the limit of " + std::to_string(options.max_queued));
      api::Response res = EarlyError(http::status::service_unavailable, "busy",
                                     "the daemon is checking " +
                                         std::to_string(options.max_queued) +
                                         " units already; retry in a second with the same "
                                         "idempotency_key",
                                     "");
      res.set(http::field::retry_after, "1");
      co_return res;
    }
    const auto queued_at = std::chrono::steady_clock::now();
    api::Response res = co_await asio::co_spawn(
        workers.get_executor(),
        [&]() -> asio::awaitable<api::Response> {
          struct Release {
            std::atomic<std::size_t>& n;
            ~Release() { n.fetch_sub(1); }
          } release{offloaded};
          if (std::chrono::steady_clock::now() - queued_at > options.queue_timeout) {
            api::Response busy = EarlyError(
                http::status::service_unavailable, "busy",
                "the request waited longer than " +
                    std::to_string(options.queue_timeout.count()) +
                    " ms for a worker and was not run; retry with the same idempotency_key",
                "");
            busy.set(http::field::retry_after, "1");
            co_return busy;
          }
          co_return handler(request, peer);
        },
        asio::use_awaitable);
    co_return res;
  }

  void Track(const std::shared_ptr<Connection>& c) {
    std::lock_guard lock(connections_mutex);
    // Forget closed connections as we go, so the list stays as long as the open ones.
    connections.remove_if([](const std::weak_ptr<Connection>& w) { return w.expired(); });
    connections.push_back(c);
  }

  // At the cap: closes the connection idle longest (no request begun, or draining after a
  // refusal) to make room for a new one; false if every open connection is busy with a
  // request (being read past its header, handled, or answered), which is never closed here.
  // Called on the acceptor's strand; the sessions change their states on their own strands.
  bool ShedOldestIdle() {
    std::shared_ptr<Connection> victim;
    {
      std::lock_guard lock(connections_mutex);
      // The one found may begin a request before it is marked shed: then look again (a few
      // times; a connection cannot be taken from a request it has begun).
      for (int attempt = 0; attempt < 8 && !victim; ++attempt) {
        std::shared_ptr<Connection> oldest;
        int oldest_state = Connection::kIdle;
        std::uint64_t oldest_since = 0;
        for (const auto& weak : connections) {
          auto c = weak.lock();
          if (!c) continue;
          const int state = c->state;
          if (state != Connection::kIdle && state != Connection::kLinger) continue;
          const std::uint64_t since = c->idle_since;
          if (!oldest || since < oldest_since) {
            oldest = std::move(c);
            oldest_state = state;
            oldest_since = since;
          }
        }
        if (!oldest) return false;
        if (oldest->state.compare_exchange_strong(oldest_state, Connection::kShed)) {
          victim = std::move(oldest);
        }
      }
    }
    if (!victim) return false;
    // Its slot is the new connection's now; its socket is closed on its own strand (a closed
    // socket's pending read ends with operation_aborted, and the session ends).
    open_connections.fetch_sub(1);
    asio::post(victim->executor, [victim] {
      if (victim->close) victim->close();
    });
    return true;
  }

  // Writes an answer after which the connection closes (the request was refused before or
  // while its body was read, so where the next one would start is unknown); whether it was
  // written, so that the session closes it gracefully (Linger).
  template <class Stream>
  asio::awaitable<bool> WriteLast(Stream& stream, api::Response& res) {
    res.keep_alive(false);  // Connection: close
    error_code ec;
    beast::get_lowest_layer(stream).expires_after(options.write_timeout);
    co_await http::async_write(stream, res, asio::redirect_error(asio::use_awaitable, ec));
    co_return !ec;
  }

  // The graceful close after an answer sent before the request's body was read (kLingerTime,
  // kLingerBytes): our sending side ends (FIN after the answer), whatever the client still
  // sends is read and dropped until it closes, `deadline` passes or kLingerBytes came; then
  // the session closes the socket. Never holds a thread: the reads are asynchronous, and
  // the tcp_stream's timer ends the last one at the deadline.
  static asio::awaitable<void> Drain(beast::tcp_stream& tcp,
                                     std::chrono::steady_clock::time_point deadline) {
    error_code ec;
    tcp.socket().shutdown(tcp::socket::shutdown_send, ec);
    if (ec) co_return;
    tcp.expires_at(deadline);
    std::array<char, 16 * 1024> scratch;  // in the coroutine's frame, one per draining connection
    for (std::size_t drained = 0; drained < kLingerBytes;) {
      drained += co_await tcp.async_read_some(asio::buffer(scratch),
                                              asio::redirect_error(asio::use_awaitable, ec));
      if (ec) break;  // the client closed (eof), the deadline, or a stop or shed closed it
    }
  }

  static asio::awaitable<void> Linger(beast::tcp_stream& stream) {
    co_await Drain(stream, std::chrono::steady_clock::now() + kLingerTime);
  }

  // Over TLS the same after our close_notify. SSL_shutdown would wait for the client's
  // close_notify, which comes (if ever) after the rest of the body it is still sending, as
  // TLS records OpenSSL would have to decrypt only to drop. So the connection is marked as if
  // the client's close_notify had come: SSL_shutdown then writes ours and completes at once
  // (a unidirectional shutdown, which RFC 8446 6.1 allows: the answer is complete and
  // authenticated before it), and the rest is drained as raw TCP bytes, never decrypted:
  // nothing the client sends after our answer is read as TLS again, and the TLS object is
  // not used after.
  static asio::awaitable<void> Linger(beast::ssl_stream<beast::tcp_stream>& stream) {
    const auto deadline = std::chrono::steady_clock::now() + kLingerTime;
    auto& tcp = beast::get_lowest_layer(stream);
    tcp.expires_at(deadline);  // bounds the close_notify's write too
    ::SSL_set_shutdown(stream.native_handle(), SSL_RECEIVED_SHUTDOWN);
    error_code ec;
    co_await stream.async_shutdown(asio::redirect_error(asio::use_awaitable, ec));
    if (ec == beast::error::timeout || ec == asio::error::operation_aborted) co_return;
    co_await Drain(tcp, deadline);
  }

  // Serves requests until the connection closes; true if its last answer went out before its
  // request was read to its end (then the session lingers before closing, see kLingerTime).
  template <class Stream>
  asio::awaitable<bool> Serve(Stream& stream, std::shared_ptr<Connection> conn, std::string peer) {
    beast::flat_buffer buffer;
    for (bool first = true;; first = false) {
      // Idle from here until its next header is read (a new connection is idle from its accept).
      if (!first) conn->BecomeIdle();
      if (stopping || conn->state == Connection::kShed) co_return false;
      http::request_parser<http::string_body> parser;
      parser.body_limit(options.body_limit);
      parser.header_limit(64 * 1024);
      beast::get_lowest_layer(stream).expires_after(options.read_timeout);
      error_code ec;
      co_await http::async_read_header(stream, buffer, parser,
                                       asio::redirect_error(asio::use_awaitable, ec));
      if (!conn->BecomeBusy()) co_return false;  // shed (its socket closed) while idle
      if (ec == http::error::body_limit) {
        // Beast compares Content-Length with the limit as soon as the header is parsed.
        api::Response res =
            EarlyError(http::status::payload_too_large, "body_too_large",
                       "the body is larger than the limit of " +
                           std::to_string(options.body_limit) + " bytes (serve --body-limit)",
                       "Content-Length");
        co_return co_await WriteLast(stream, res);
      }
      if (ec) {
        if (ec != http::error::end_of_stream && ec != asio::error::operation_aborted &&
            ec != beast::error::timeout && ec != asio::error::eof &&
            ec != asio::error::connection_reset && ec != asio::error::bad_descriptor) {
          api::Response res = EarlyError(http::status::bad_request, "malformed_http",
                                         "not an HTTP/1.1 request: " + ec.message(), "");
          co_return co_await WriteLast(stream, res);
        }
        co_return false;
      }
      const auto length = parser.content_length();
      if (length && *length > options.body_limit) {
        api::Response res =
            EarlyError(http::status::payload_too_large, "body_too_large",
                       "the body has " + std::to_string(*length) + " bytes; the limit is " +
                           std::to_string(options.body_limit) + " (serve --body-limit)",
                       "Content-Length");
        co_return co_await WriteLast(stream, res);
      }
      if (options.screen) {
        // Refused on the header alone (no route, no valid token): the body is never read, so
        // the connection cannot be reused and is closed after the answer.
        if (auto refused = options.screen(parser.get(), peer)) {
          co_return co_await WriteLast(stream, *refused);
        }
      }
      if (Iequals(api::Header(parser.get(), http::field::expect), "100-continue")) {
        http::response<http::empty_body> go_on{http::status::continue_, 11};
        co_await http::async_write(stream, go_on, asio::redirect_error(asio::use_awaitable, ec));
        if (ec) co_return false;
      }
      co_await http::async_read(stream, buffer, parser,
                                asio::redirect_error(asio::use_awaitable, ec));
      if (ec == http::error::body_limit) {
        api::Response res = EarlyError(
            http::status::payload_too_large, "body_too_large",
            "the body is larger than the limit of " + std::to_string(options.body_limit) + " bytes",
            "body");
        co_return co_await WriteLast(stream, res);
      }
      if (ec && ec.category() == http::make_error_code(http::error::bad_chunk).category() &&
          ec != http::error::partial_message && ec != http::error::end_of_stream) {
        // A body that breaks HTTP (a bad chunk size, a bad chunk extension): answered, and the
        // connection closed, since where the next request starts is unknown.
        api::Response res = EarlyError(http::status::bad_request, "malformed_http",
                                       "the body is not valid HTTP/1.1: " + ec.message(), "body");
        co_return co_await WriteLast(stream, res);
      }
      if (ec) co_return false;  // timeout or the peer went away mid-request: nothing to answer
      api::Request request = parser.release();
      api::Response res = co_await Answer(request, peer);
      const bool keep_alive = request.keep_alive() && !stopping;
      res.keep_alive(keep_alive);
      conn->idle_since = ++sequence;  // idle from its answer on, once that is written
      beast::get_lowest_layer(stream).expires_after(options.write_timeout);
      co_await http::async_write(stream, res, asio::redirect_error(asio::use_awaitable, ec));
      if (ec || !keep_alive) co_return false;
    }
  }

  asio::awaitable<void> Session(tcp::socket socket, std::shared_ptr<Connection> conn) {
    // Its slot is released when the session ends, unless the acceptor released it on shedding.
    struct Release {
      std::atomic<int>& n;
      Connection& c;
      ~Release() {
        if (c.state.exchange(Connection::kClosed) != Connection::kShed) n.fetch_sub(1);
      }
    } release{open_connections, *conn};
    error_code ec;
    const auto endpoint = socket.remote_endpoint(ec);
    const std::string peer =
        ec ? "" : endpoint.address().to_string() + ":" + std::to_string(endpoint.port());
    socket.set_option(tcp::no_delay(true), ec);
    if (ssl) {
      beast::ssl_stream<beast::tcp_stream> stream(beast::tcp_stream(std::move(socket)), *ssl);
      conn->close = [&stream] {
        error_code ignored;
        beast::get_lowest_layer(stream).socket().close(ignored);
      };
      // Shed, or the stop begun, before its session began (then `close` was not there yet):
      // the socket closes here.
      if (conn->state != Connection::kShed && !stopping) {
        beast::get_lowest_layer(stream).expires_after(options.read_timeout);
        co_await stream.async_handshake(asio::ssl::stream_base::server,
                                        asio::redirect_error(asio::use_awaitable, ec));
        if (!ec) {
          const bool linger = co_await Serve(stream, conn, peer);
          const bool shed = !conn->Lingering(++sequence);  // shed: its close is on its way
          if (!shed && linger) {
            co_await Linger(stream);
          } else if (!shed) {
            // The client's close_notify, if it sends one (up to 2 s; it may be shed meanwhile).
            beast::get_lowest_layer(stream).expires_after(std::chrono::seconds(2));
            co_await stream.async_shutdown(asio::redirect_error(asio::use_awaitable, ec));
          }
        }
      }
      conn->close = nullptr;
    } else {
      beast::tcp_stream stream(std::move(socket));
      conn->close = [&stream] {
        error_code ignored;
        stream.socket().close(ignored);
      };
      if (conn->state != Connection::kShed) {
        const bool linger = co_await Serve(stream, conn, peer);
        if (linger && conn->Lingering(++sequence)) {
          co_await Linger(stream);
        } else {
          stream.socket().shutdown(tcp::socket::shutdown_send, ec);
        }
      }
      conn->close = nullptr;
    }
  }

  // Over the connection cap: a short 503 written without waiting (a full socket buffer just
  // loses it), then the socket is closed. The client sees a clean refusal, not a hang.
  static void Refuse(tcp::socket& socket) {
    static const std::string kBusy = [] {
      const std::string body =
          "{\"error\": {\"code\": \"busy\", \"message\": \"too many open connections; retry in "
          "a second\", \"field\": null}}\n";
      return "HTTP/1.1 503 Service Unavailable\r\nServer: epsqc\r\nRetry-After: 1\r\n"
             "Content-Type: application/json\r\nConnection: close\r\nContent-Length: " +
             std::to_string(body.size()) + "\r\n\r\n" + body;
    }();
    error_code ec;
    socket.non_blocking(true, ec);
    socket.write_some(asio::buffer(kBusy), ec);
    socket.shutdown(tcp::socket::shutdown_both, ec);
    socket.close(ec);
  }

  asio::awaitable<void> Accept() {
    asio::steady_timer backoff(control);
    // Accept failures since the last log line, and when it was: one line at most every 10 s,
    // so a long descriptor shortage cannot fill the disk with its log.
    long failures = 0;
    auto last_logged = std::chrono::steady_clock::now() - std::chrono::hours(1);
    for (;;) {
      tcp::socket socket(asio::make_strand(ioc));
      error_code ec;
      co_await acceptor.async_accept(socket, asio::redirect_error(asio::use_awaitable, ec));
      if (stopping || ec == asio::error::operation_aborted) co_return;
      if (ec) {
        // E.g. out of file descriptors (EMFILE): the pending connection stays in the backlog,
        // so accepting again at once would spin a core. Wait until connections close.
        ++failures;
        const auto now = std::chrono::steady_clock::now();
        if (now - last_logged >= std::chrono::seconds(10)) {
          log("accept_error", ec.message() + " (" + std::to_string(failures) +
                                  " accept failures since the last report); accepting again "
                                  "every 100 ms");
          failures = 0;
          last_logged = now;
        }
        backoff.expires_after(std::chrono::milliseconds(100));
        co_await backoff.async_wait(asio::redirect_error(asio::use_awaitable, ec));
        continue;
      }
      if (open_connections.fetch_add(1) >= options.max_connections) {
        // At the cap: an idle connection (idle longest first) makes room for this one; only
        // when every connection is busy with a request is this one refused.
        if (!ShedOldestIdle()) {
          open_connections.fetch_sub(1);
          log("busy",
              "open connections at the limit of " + std::to_string(options.max_connections));
          if (options.at_connection_limit) options.at_connection_limit(false);
          Refuse(socket);
          continue;
        }
        if (options.at_connection_limit) options.at_connection_limit(true);
        ++shed_unreported;
        const auto now = std::chrono::steady_clock::now();
        if (now - shed_logged >= std::chrono::seconds(10)) {
          log("shed", std::to_string(shed_unreported) +
                          " idle connections closed since the last report to make room at the "
                          "limit of " +
                          std::to_string(options.max_connections) +
                          " open connections (idle longest first)");
          shed_unreported = 0;
          shed_logged = now;
        }
      }
      // Stamped and tracked here, in the order of accept, so the first accepted of two idle
      // connections is shed first even before their sessions run.
      auto conn = std::make_shared<Connection>();
      conn->executor = socket.get_executor();
      conn->idle_since = ++sequence;
      Track(conn);
      const auto executor = socket.get_executor();
      asio::co_spawn(executor, Session(std::move(socket), std::move(conn)), asio::detached);
    }
  }

  void BeginStop() {
    if (stopping.exchange(true)) return;
    log("stopping", "finishing requests in flight");
    error_code ignored;
    acceptor.close(ignored);
    signals.cancel(ignored);
    std::lock_guard lock(connections_mutex);
    for (const auto& weak : connections) {
      if (auto conn = weak.lock()) {
        asio::post(conn->executor, [conn] {
          if (conn->state == Connection::kIdle && conn->close) conn->close();
        });
      }
    }
  }
};

Server::Server(ServerOptions options, Handler handler, EventLog log)
    : impl_(std::make_unique<Impl>(std::move(options), std::move(handler), std::move(log))) {
  ServerOptions& o = impl_->options;
  if (o.tls_cert.has_value() != o.tls_key.has_value()) {
    throw std::invalid_argument("TLS needs both --tls-cert and --tls-key");
  }
  if (o.tls_cert) {
    impl_->ssl.emplace(asio::ssl::context::tls_server);
    impl_->ssl->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                            asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 |
                            asio::ssl::context::no_tlsv1_1 | asio::ssl::context::single_dh_use);
    error_code ec;
    impl_->ssl->use_certificate_chain_file(*o.tls_cert, ec);
    if (ec)
      throw std::invalid_argument(*o.tls_cert +
                                  ": cannot load the TLS certificate: " + ec.message());
    impl_->ssl->use_private_key_file(*o.tls_key, asio::ssl::context::pem, ec);
    if (ec) throw std::invalid_argument(*o.tls_key + ": cannot load the TLS key: " + ec.message());
  }
  error_code ec;
  const auto address = asio::ip::make_address(o.address, ec);
  if (ec) throw std::runtime_error("'" + o.address + "' is not an IP address");
  const tcp::endpoint endpoint(address, o.port);
  auto& acceptor = impl_->acceptor;
  acceptor.open(endpoint.protocol(), ec);
  if (!ec) acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(endpoint, ec);
  if (!ec) acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    throw std::runtime_error("cannot listen on " + o.address + ":" + std::to_string(o.port) + ": " +
                             ec.message());
  }
}

Server::~Server() = default;

unsigned short Server::port() const { return impl_->acceptor.local_endpoint().port(); }
bool Server::tls() const { return impl_->ssl.has_value(); }

void Server::Run(bool handle_signals) {
  Impl& impl = *impl_;
  if (handle_signals) {
    impl.signals.add(SIGINT);
    impl.signals.add(SIGTERM);
    impl.signals.async_wait([&impl](const error_code& ec, int signal) {
      if (!ec) {
        impl.log("signal", signal == SIGTERM ? "SIGTERM" : "SIGINT");
        impl.BeginStop();
      }
    });
  }
  asio::co_spawn(impl.control, impl.Accept(), asio::detached);
  const int threads = impl.options.threads > 0
                          ? impl.options.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back([&impl] { impl.ioc.run(); });
  impl.ioc.run();
  for (auto& t : pool) t.join();
  // Every connection is closed, so no offloaded request is left: the workers may go.
  impl.workers.join();
}

void Server::Stop() {
  asio::post(impl_->control, [impl = impl_.get()] { impl->BeginStop(); });
}

}  // namespace epsqc::http_server
