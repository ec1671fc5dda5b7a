// The connection loop of the stroke service's HTTP server (docs/service.md "Security
// and limits"): cpp-httplib's request parser and router on a socket stream of our own,
// which gives what httplib 0.11 lacks:
//  - a time limit per request (from its first byte to its last: request line, headers
//    and body), not per read: a client that dribbles bytes is cut at the limit and
//    answered 408;
//  - a bound on the request head while it is read: the request line (8 KiB, 414) and
//    the header lines (max_header_bytes, 431) are refused as soon as they are too long,
//    before httplib has buffered them; a control byte in the head is refused at once
//    (400), without waiting for a line end;
//  - answers to clients that half-close their side after a request (httplib's own
//    stream treats a peer that has sent FIN as gone and drops the answer);
//  - a close after a refusal whose body was not read (so that it is never parsed as the
//    next request), with a lingering close (the unread input is drained for a moment)
//    so that the refusal is not lost to a TCP reset;
//  - pipelined requests kept (the read buffer belongs to the connection, not to one
//    request), and a server stop noticed between requests within 50 ms;
//  - few system calls per kept-alive request (each is costly on a VM): the wait for the
//    next request is one blocking recv() into the connection's buffer (its receive
//    timeout is the 50 ms slice), the answer's head and body go out gathered in one
//    sendmsg() (an interim answer such as 100 Continue is flushed before any wait for
//    input), and the peer's and the local address are asked once per connection.
//    A request that arrives in one segment and its answer cost one recv and one send.
//
// Threads: every worker serves one connection at a time; the state of the request it
// is receiving is thread-local (CurrentRequestGuard), read by the service's handlers.
#pragma once

#include <httplib.h>

#include <chrono>
#include <cstddef>

namespace fastcal::service {

struct GuardLimits {
  double request_timeout_s = 5;          // first byte of a request to its last (408 beyond)
  double write_timeout_s = 5;            // longest wait to send the next bytes of an answer
  double keep_alive_timeout_s = 5;       // idle time between two requests of a connection
  size_t keep_alive_max_count = 10000;   // requests per connection
  size_t max_request_line_bytes = 8192;  // the request line with its CRLF (414 beyond; httplib's limit)
  size_t max_header_bytes = 8192;        // the header lines with their CRLFs, without the blank line (431 beyond)
  double linger_s = 0.5;                 // lingering close: how long unread input is drained after a refusal
  bool Check() const;
};

// What the stream saw of the request being received on this worker thread.
struct RequestGuard {
  bool timed_out = false;  // the request's time limit passed before it was received (408)
  bool request_line_too_long = false;
  bool headers_too_large = false;  // the header lines passed max_header_bytes (431)
  bool control_byte = false;       // a byte < 0x20 (but HT, CR, LF) or 0x7F in the request head (400)
  bool peer_closed = false;        // the client closed (or half-closed) its side during the request
  bool close_after = false;        // set by handlers that answer without reading the body: close the connection
  size_t head_bytes = 0;           // bytes of the request head so far (request line, headers, blank line)
};

// The guard of the request the calling thread is serving; nullptr outside a request of
// a GuardedHttpServer (e.g. on the accept thread).
RequestGuard* CurrentRequestGuard();

class GuardedHttpServer : public httplib::Server {
 public:
  // `limits` must pass Check() (std::invalid_argument otherwise).
  explicit GuardedHttpServer(const GuardLimits& limits);
  const GuardLimits& limits() const { return limits_; }

 private:
  // Called by httplib's accept loop for each accepted socket (on a worker thread).
  bool process_and_close_socket(socket_t sock) override;
  GuardLimits limits_;
};

}  // namespace fastcal::service
