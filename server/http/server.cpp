#include "server/http/server.hpp"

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

// One connection as the stop procedure sees it. Touched only on the connection's strand.
struct Connection {
  asio::any_io_executor executor;
  bool idle = false;            // waiting for the next request
  std::function<void()> close;  // closes the socket (set by the session)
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
  // Sessions running (counted at accept, released when the session ends).
  std::atomic<int> open_connections{0};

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

  // Writes an answer after which the connection closes (the request was refused before or
  // while its body was read, so where the next one would start is unknown).
  template <class Stream>
  asio::awaitable<void> WriteLast(Stream& stream, api::Response& res) {
    res.keep_alive(false);
    error_code ec;
    beast::get_lowest_layer(stream).expires_after(options.write_timeout);
    co_await http::async_write(stream, res, asio::redirect_error(asio::use_awaitable, ec));
  }

  template <class Stream>
  asio::awaitable<void> Serve(Stream& stream, std::shared_ptr<Connection> conn, std::string peer) {
    beast::flat_buffer buffer;
    for (;;) {
      if (stopping) break;
      http::request_parser<http::string_body> parser;
      parser.body_limit(options.body_limit);
      parser.header_limit(64 * 1024);
      beast::get_lowest_layer(stream).expires_after(options.read_timeout);
      error_code ec;
      conn->idle = true;
      co_await http::async_read_header(stream, buffer, parser,
                                       asio::redirect_error(asio::use_awaitable, ec));
      conn->idle = false;
      if (ec == http::error::body_limit) {
        // Beast compares Content-Length with the limit as soon as the header is parsed.
        api::Response res =
            EarlyError(http::status::payload_too_large, "body_too_large",
                       "the body is larger than the limit of " +
                           std::to_string(options.body_limit) + " bytes (serve --body-limit)",
                       "Content-Length");
        co_await WriteLast(stream, res);
        break;
      }
      if (ec) {
        if (ec != http::error::end_of_stream && ec != asio::error::operation_aborted &&
            ec != beast::error::timeout && ec != asio::error::eof &&
            ec != asio::error::connection_reset && ec != asio::error::bad_descriptor) {
          api::Response res = EarlyError(http::status::bad_request, "malformed_http",
                                         "not an HTTP/1.1 request: " + ec.message(), "");
          co_await WriteLast(stream, res);
        }
        break;
      }
      const auto length = parser.content_length();
      if (length && *length > options.body_limit) {
        api::Response res =
            EarlyError(http::status::payload_too_large, "body_too_large",
                       "the body has " + std::to_string(*length) + " bytes; the limit is " +
                           std::to_string(options.body_limit) + " (serve --body-limit)",
                       "Content-Length");
        co_await WriteLast(stream, res);
        break;
      }
      if (options.screen) {
        // Refused on the header alone (no route, no valid token): the body is never read, so
        // the connection cannot be reused and is closed after the answer.
        if (auto refused = options.screen(parser.get(), peer)) {
          co_await WriteLast(stream, *refused);
          break;
        }
      }
      if (Iequals(api::Header(parser.get(), http::field::expect), "100-continue")) {
        http::response<http::empty_body> go_on{http::status::continue_, 11};
        co_await http::async_write(stream, go_on, asio::redirect_error(asio::use_awaitable, ec));
        if (ec) break;
      }
      co_await http::async_read(stream, buffer, parser,
                                asio::redirect_error(asio::use_awaitable, ec));
      if (ec == http::error::body_limit) {
        api::Response res = EarlyError(
            http::status::payload_too_large, "body_too_large",
            "the body is larger than the limit of " + std::to_string(options.body_limit) + " bytes",
            "body");
        co_await WriteLast(stream, res);
        break;
      }
      if (ec && ec.category() == http::make_error_code(http::error::bad_chunk).category() &&
          ec != http::error::partial_message && ec != http::error::end_of_stream) {
        // A body that breaks HTTP (a bad chunk size, a bad chunk extension): answered, and the
        // connection closed, since where the next request starts is unknown.
        api::Response res = EarlyError(http::status::bad_request, "malformed_http",
                                       "the body is not valid HTTP/1.1: " + ec.message(), "body");
        co_await WriteLast(stream, res);
        break;
      }
      if (ec) break;  // timeout or the peer went away mid-request: nothing to answer
      api::Request request = parser.release();
      api::Response res = co_await Answer(request, peer);
      const bool keep_alive = request.keep_alive() && !stopping;
      res.keep_alive(keep_alive);
      beast::get_lowest_layer(stream).expires_after(options.write_timeout);
      co_await http::async_write(stream, res, asio::redirect_error(asio::use_awaitable, ec));
      if (ec || !keep_alive) break;
    }
  }

  asio::awaitable<void> Session(tcp::socket socket) {
    struct Count {
      std::atomic<int>& n;
      ~Count() { n.fetch_sub(1); }
    } count{open_connections};
    auto conn = std::make_shared<Connection>();
    conn->executor = socket.get_executor();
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
      Track(conn);
      beast::get_lowest_layer(stream).expires_after(options.read_timeout);
      co_await stream.async_handshake(asio::ssl::stream_base::server,
                                      asio::redirect_error(asio::use_awaitable, ec));
      if (!ec) {
        co_await Serve(stream, conn, peer);
        beast::get_lowest_layer(stream).expires_after(std::chrono::seconds(2));
        co_await stream.async_shutdown(asio::redirect_error(asio::use_awaitable, ec));
      }
      conn->close = nullptr;
    } else {
      beast::tcp_stream stream(std::move(socket));
      conn->close = [&stream] {
        error_code ignored;
        stream.socket().close(ignored);
      };
      Track(conn);
      co_await Serve(stream, conn, peer);
      stream.socket().shutdown(tcp::socket::shutdown_send, ec);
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
        open_connections.fetch_sub(1);
        log("busy", "open connections at the limit of " + std::to_string(options.max_connections));
        Refuse(socket);
        continue;
      }
      const auto executor = socket.get_executor();
      asio::co_spawn(executor, Session(std::move(socket)), asio::detached);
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
          if (conn->idle && conn->close) conn->close();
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
