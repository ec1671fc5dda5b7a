#include "service/guarded_http.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace fastcal::service {

namespace {

using Clock = std::chrono::steady_clock;

thread_local RequestGuard* tl_guard = nullptr;

// Milliseconds from now to `t` for poll(), rounded up, >= 0.
int MsUntil(Clock::time_point t) {
  const auto d = std::chrono::duration_cast<std::chrono::microseconds>(t - Clock::now()).count();
  if (d <= 0) return 0;
  return static_cast<int>(std::min<long long>((d + 999) / 1000, INT_MAX));
}

Clock::duration SecondsToDuration(double s) { return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s)); }

// poll() for `events` until `deadline`; > 0 ready, 0 timed out, < 0 error.
int PollUntil(int fd, short events, Clock::time_point deadline) {
  for (;;) {
    pollfd p{fd, events, 0};
    const int r = ::poll(&p, 1, MsUntil(deadline));
    if (r < 0 && errno == EINTR) continue;
    if (r == 0 && Clock::now() < deadline) continue;  // rounding: wait out the rest
    return r;
  }
}

void AddressOf(int fd, bool peer, std::string* ip, int* port) {
  sockaddr_storage a{};
  socklen_t len = sizeof a;
  const int r = peer ? ::getpeername(fd, reinterpret_cast<sockaddr*>(&a), &len) : ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ip->clear();
  *port = 0;
  if (r != 0) return;
  char buf[INET6_ADDRSTRLEN] = {};
  if (a.ss_family == AF_INET) {
    const auto* s = reinterpret_cast<const sockaddr_in*>(&a);
    ::inet_ntop(AF_INET, &s->sin_addr, buf, sizeof buf);
    *port = ntohs(s->sin_port);
  } else if (a.ss_family == AF_INET6) {
    const auto* s = reinterpret_cast<const sockaddr_in6*>(&a);
    ::inet_ntop(AF_INET6, &s->sin6_addr, buf, sizeof buf);
    *port = ntohs(s->sin6_port);
  }
  *ip = buf;
}

// A connection's socket with its own read buffer (kept across the requests of the
// connection). The request head is handed to httplib one byte at a time (its line
// reader asks for one), so the head can be checked and bounded byte by byte; when a
// limit is hit the stream ends (read returns 0) and httplib answers the partial request
// 400, which the service's error handler turns into the status the guard names.
class GuardedStream final : public httplib::Stream {
 public:
  GuardedStream(int fd, const GuardLimits& limits) : fd_(fd), limits_(limits) {}

  // Waits until the first bytes of a request are at hand (buffered, or received into
  // the buffer), for at most the keep-alive timeout; false if none came, the peer closed
  // or the server stopped. One blocking recv() per request (the socket's receive
  // timeout is the 50 ms slice in which a server stop is noticed), no poll() first.
  bool WaitForRequest(const std::atomic<socket_t>& server_socket) {
    if (!Flush()) return false;
    if (off_ < len_) return true;
    if (!receive_timeout_set_) {
      const timeval slice{0, static_cast<suseconds_t>(std::chrono::duration_cast<std::chrono::microseconds>(kReceiveSlice).count())};
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &slice, sizeof slice);
      receive_timeout_set_ = true;
    }
    const auto idle_end = Clock::now() + SecondsToDuration(limits_.keep_alive_timeout_s);
    off_ = len_ = 0;
    while (server_socket != INVALID_SOCKET) {
      const ssize_t n = ::recv(fd_, buf_, sizeof buf_, 0);
      if (n > 0) {
        len_ = static_cast<size_t>(n);
        return true;
      }
      if (n == 0) return false;
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) return false;
      if (Clock::now() >= idle_end) return false;
    }
    return false;
  }

  void BeginRequest(RequestGuard* guard) {
    guard_ = guard;
    *guard_ = RequestGuard{};
    deadline_ = Clock::now() + SecondsToDuration(limits_.request_timeout_s);
    phase_ = Phase::kRequestLine;
    line_bytes_ = header_bytes_ = 0;
    stopped_ = false;
  }
  bool stopped() const { return stopped_; }

  bool is_readable() const override { return off_ < len_ || PollUntil(fd_, POLLIN, deadline_) > 0; }
  bool is_writable() const override {
    // No liveness peek (httplib's own stream drops answers to peers that have shut their
    // sending side): a half-closed client still reads the answer.
    return PollUntil(fd_, POLLOUT, Clock::now() + SecondsToDuration(limits_.write_timeout_s)) > 0;
  }

  ssize_t read(char* ptr, size_t size) override {
    if (size == 0) return 0;
    if (stopped_) {
      // A stop in the head ends the line httplib is reading (so that it answers the
      // partial request instead of taking it for a closed connection), then the input.
      if (!end_line_) return 0;
      end_line_ = false;
      *ptr = '\n';
      return 1;
    }
    if (phase_ != Phase::kBody) {
      // The head: one byte at a time, checked.
      if (off_ == len_) {
        const ssize_t n = Fill();
        if (n <= 0) return stopped_ ? read(ptr, size) : n;  // stopped: ends the line
      }
      const char c = buf_[off_];
      if (!AcceptHeadByte(static_cast<unsigned char>(c))) return read(ptr, size);  // stopped: ends the line
      ++off_;
      *ptr = c;
      return 1;
    }
    if (off_ < len_) {
      const size_t n = std::min(size, len_ - off_);
      std::memcpy(ptr, buf_ + off_, n);
      off_ += n;
      return static_cast<ssize_t>(n);
    }
    if (size >= sizeof buf_) {
      const ssize_t n = RecvUntilDeadline(ptr, size);
      if (stopped_) return 0;
      if (n == 0 && guard_) guard_->peer_closed = true;
      return n;
    }
    const ssize_t n = Fill();
    if (n <= 0) return n;
    return read(ptr, size);
  }

  // The answer is gathered: writes are kept in the connection's output buffer (reused
  // across requests) and sent with the next large write in one sendmsg (head and body
  // together: one system call and one segment on loopback), or by Flush() once the
  // answer is complete (end of the request, or before waiting for input). A write
  // reports its whole size when kept; a failure to send surfaces at the next send.
  ssize_t write(const char* ptr, size_t size) override {
    if (size == 0) return 0;
    if (out_.size() + size <= kGatherBytes) {
      out_.append(ptr, size);
      return static_cast<ssize_t>(size);
    }
    return SendAll(ptr, size) ? static_cast<ssize_t>(size) : -1;
  }

  // Sends what the output buffer holds; false if it could not be sent within the write
  // timeout (or the peer is gone).
  bool Flush() { return out_.empty() || SendAll(nullptr, 0); }

  // The addresses do not change during a connection: asked once (two system calls per
  // connection instead of per request; httplib asks for both on every request).
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    if (!remote_known_) AddressOf(fd_, true, &remote_ip_, &remote_port_), remote_known_ = true;
    ip = remote_ip_, port = remote_port_;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    if (!local_known_) AddressOf(fd_, false, &local_ip_, &local_port_), local_known_ = true;
    ip = local_ip_, port = local_port_;
  }
  socket_t socket() const override { return fd_; }

 private:
  enum class Phase { kRequestLine, kHeaders, kBody };
  static constexpr size_t kGatherBytes = 16384;  // writes up to this (with what is kept) are gathered
  static constexpr std::chrono::milliseconds kReceiveSlice{50};  // the socket's receive timeout (a server stop is seen within it)

  // Sends the output buffer, then [ptr, ptr + size), as one sendmsg where the socket
  // takes it (without waiting first: the socket buffer has room for most answers);
  // waits up to the write timeout only when it is full. Empties the output buffer.
  bool SendAll(const char* ptr, size_t size) {
    iovec v[2] = {{out_.data(), out_.size()}, {const_cast<char*>(ptr), size}};
    int first = out_.empty() ? 1 : 0;
    const int count = size ? 2 : 1;
    bool ok = true;
    while (first < count) {
      msghdr m{};
      m.msg_iov = v + first;
      m.msg_iovlen = static_cast<size_t>(count - first);
      const ssize_t n = ::sendmsg(fd_, &m, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n <= 0) {
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK) && is_writable()) continue;
        ok = false;
        break;
      }
      // Skip what went: whole iovecs, then the front of a partly sent one.
      size_t left = static_cast<size_t>(n);
      while (first < count && left >= v[first].iov_len) left -= v[first++].iov_len;
      if (first < count) {
        v[first].iov_base = static_cast<char*>(v[first].iov_base) + left;
        v[first].iov_len -= left;
      }
    }
    out_.clear();
    return ok;
  }
  // Waits for input until the request's deadline; false (and the guard's timed_out) if
  // it passed, false on a poll error.
  bool WaitReadable() {
    if (!Flush()) return false;  // an answer kept in the buffer (e.g. 100 Continue) goes before waiting
    const int r = PollUntil(fd_, POLLIN, deadline_);
    if (r == 0 && guard_) Stop(&RequestGuard::timed_out);
    return r > 0;
  }
  // Receives what comes before the request's deadline: > 0 bytes, 0 the peer closed,
  // < 0 an error or the deadline (then the stream is stopped with timed_out: callers
  // check stopped() first). One blocking
  // recv() (a client that sends its head and body in two sends costs one more, not a
  // poll and two): the socket's receive timeout is the 50 ms slice, and the last slice
  // before the deadline is waited by poll(), so that the limit holds to the millisecond.
  ssize_t RecvUntilDeadline(char* p, size_t n) {
    if (!Flush()) return -1;  // an answer kept in the buffer (e.g. 100 Continue) goes before waiting
    while (receive_timeout_set_ && deadline_ - Clock::now() > kReceiveSlice) {
      const ssize_t k = ::recv(fd_, p, n, 0);
      if (k >= 0) return k;
      if (errno != EINTR && errno != EAGAIN && errno != EWOULDBLOCK) return -1;
    }
    if (!WaitReadable()) return -1;
    return Recv(p, n);
  }
  ssize_t Recv(char* p, size_t n) {
    for (;;) {
      const ssize_t k = ::recv(fd_, p, n, 0);
      if (k < 0 && errno == EINTR) continue;
      return k;
    }
  }
  // Refills the empty buffer: > 0 bytes, 0 the peer closed or a limit stopped the
  // stream, < 0 an error.
  ssize_t Fill() {
    off_ = len_ = 0;
    if (guard_ && Clock::now() >= deadline_) {  // also when the bytes keep coming
      Stop(&RequestGuard::timed_out);
      return 0;
    }
    const ssize_t n = RecvUntilDeadline(buf_, sizeof buf_);
    if (stopped_) return 0;
    if (n > 0) len_ = static_cast<size_t>(n);
    if (n == 0 && guard_) guard_->peer_closed = true;
    return n;
  }
  // Counts and checks one byte of the head; false (the stream stops) if it breaks a limit.
  bool AcceptHeadByte(unsigned char c) {
    const bool control = (c < 0x20 && c != '\t' && c != '\r' && c != '\n') || c == 0x7f;
    if (control) return Stop(&RequestGuard::control_byte);
    ++guard_->head_bytes;
    ++line_bytes_;
    if (phase_ == Phase::kRequestLine) {
      if (c == '\n') {
        phase_ = Phase::kHeaders;
        line_bytes_ = 0;
      } else if (line_bytes_ >= limits_.max_request_line_bytes) {  // with the LF still to come: too long
        return Stop(&RequestGuard::request_line_too_long);
      }
      return true;
    }
    // Headers: the blank line (exactly CRLF, as httplib reads it) ends the head.
    if (c == '\n') {
      if (line_bytes_ == 2 && prev_ == '\r') {
        phase_ = Phase::kBody;
      } else {
        header_bytes_ += line_bytes_;
      }
      line_bytes_ = 0;
    } else if (header_bytes_ + line_bytes_ > limits_.max_header_bytes && !(line_bytes_ == 1 && c == '\r')) {
      return Stop(&RequestGuard::headers_too_large);
    }
    prev_ = c;
    return true;
  }
  bool Stop(bool RequestGuard::*flag) {
    guard_->*flag = true;
    stopped_ = true;
    end_line_ = phase_ != Phase::kBody;
    return false;
  }

  int fd_;
  const GuardLimits& limits_;
  RequestGuard* guard_ = nullptr;
  Clock::time_point deadline_ = Clock::now();
  Phase phase_ = Phase::kRequestLine;
  size_t line_bytes_ = 0, header_bytes_ = 0;
  unsigned char prev_ = 0;
  bool stopped_ = false, end_line_ = false;
  char buf_[16384];
  size_t off_ = 0, len_ = 0;
  bool receive_timeout_set_ = false;
  std::string out_;  // the answer being gathered (its capacity kept across requests)
  mutable std::string remote_ip_, local_ip_;
  mutable int remote_port_ = 0, local_port_ = 0;
  mutable bool remote_known_ = false, local_known_ = false;
};

// After a refusal whose input was not read: stop sending (FIN after the answer), then
// read and drop what the client still sends, for a moment, so that closing with unread
// input (which sends a TCP reset) does not destroy the answer before the client read it.
void LingeringClose(int fd, double linger_s) {
  ::shutdown(fd, SHUT_WR);
  const auto end = Clock::now() + SecondsToDuration(linger_s);
  char sink[4096];
  size_t drained = 0;
  while (drained < (size_t{1} << 20) && PollUntil(fd, POLLIN, end) > 0) {
    const ssize_t n = ::recv(fd, sink, sizeof sink, 0);
    if (n <= 0) break;
    drained += static_cast<size_t>(n);
  }
}

}  // namespace

bool GuardLimits::Check() const {
  auto ok = [](double s) { return std::isfinite(s) && s > 0 && s <= 3600; };
  return ok(request_timeout_s) && ok(write_timeout_s) && ok(keep_alive_timeout_s) && keep_alive_max_count >= 1 &&
         max_request_line_bytes >= 64 && max_header_bytes >= 64 && std::isfinite(linger_s) && linger_s >= 0 && linger_s <= 60;
}

RequestGuard* CurrentRequestGuard() { return tl_guard; }

GuardedHttpServer::GuardedHttpServer(const GuardLimits& limits) : limits_(limits) {
  if (!limits_.Check()) throw std::invalid_argument("GuardLimits: a time is outside (0, 3600] s, or a count or size too small");
}

bool GuardedHttpServer::process_and_close_socket(socket_t sock) {
  GuardedStream strm(sock, limits_);
  RequestGuard guard;
  bool ret = false, refused = false;
  for (size_t count = limits_.keep_alive_max_count; count > 0 && svr_sock_ != INVALID_SOCKET; --count) {
    if (!strm.WaitForRequest(svr_sock_)) break;
    strm.BeginRequest(&guard);
    tl_guard = &guard;
    bool connection_closed = false;
    ret = process_request(strm, count == 1, connection_closed, nullptr);
    tl_guard = nullptr;
    if (!strm.Flush()) break;  // the answer, in one send where it was gathered
    refused = guard.close_after || strm.stopped();
    if (!ret || connection_closed || refused) break;
  }
  if (refused) LingeringClose(sock, limits_.linger_s);
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ret;
}

}  // namespace fastcal::service
