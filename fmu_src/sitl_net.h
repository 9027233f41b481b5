/* The sockets of the two SITL bridges (sitl_bridge.c: UDP, sitl_px4.c: TCP) on POSIX and Windows: the types,
 * non-blocking mode, and a bounded wait for a socket to become readable or writable.  Header-only. */
#ifndef SITL_NET_H
#define SITL_NET_H

#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 200809L
#endif
#ifdef _WIN32
#include <winsock2.h>   /* before windows.h (loop_fmu.h) */
#include <ws2tcpip.h>
typedef SOCKET Socket;
#define BAD_SOCKET INVALID_SOCKET
#define close_socket closesocket
typedef int socklen_t_;
#define SEND_FLAGS 0
#else
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
typedef int Socket;
#define BAD_SOCKET (-1)
#define close_socket close
typedef socklen_t socklen_t_;
#ifdef MSG_NOSIGNAL
#define SEND_FLAGS MSG_NOSIGNAL
#else
#define SEND_FLAGS 0   /* (macOS: SO_NOSIGPIPE on the socket) */
#endif
#endif

#include <math.h>
#include <stdint.h>

static int net_nonblocking(Socket s) {
#ifdef _WIN32
    u_long on = 1;
    return ioctlsocket(s, FIONBIO, &on) == 0 ? 0 : -1;
#else
    int flags = fcntl(s, F_GETFL, 0);
    return flags < 0 || fcntl(s, F_SETFL, flags | O_NONBLOCK) != 0 ? -1 : 0;
#endif
}

/* poll one socket for reading (out = 0) or writing (out = 1) for ms milliseconds: > 0 ready, 0 not (or
 * interrupted), < 0 an error */
static int net_wait(Socket s, int out, int ms) {
#ifdef _WIN32
    WSAPOLLFD pfd = {s, out ? POLLWRNORM : POLLRDNORM, 0};
    return WSAPoll(&pfd, 1, ms);
#else
    struct pollfd pfd = {s, out ? POLLOUT : POLLIN, 0};
    int r = poll(&pfd, 1, ms);
    return r < 0 && errno == EINTR ? 0 : r;
#endif
}

/* Was the last socket call's failure "nothing there yet" (a non-blocking read or write that would block)? */
static int net_would_block(void) {
#ifdef _WIN32
    return WSAGetLastError() == WSAEWOULDBLOCK;
#else
    return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
#endif
}

/* ms to wait: the smaller of timeout_s and what is left until wall_end_ns (0: no wall limit) */
static int net_wait_ms(double timeout_s, uint64_t now_ns, uint64_t wall_end_ns) {
    double s = timeout_s;
    if (wall_end_ns) {
        double left = now_ns >= wall_end_ns ? 0.0 : (double)(wall_end_ns - now_ns) * 1e-9;
        if (left < s) s = left;
    }
    return s <= 0.0 ? 0 : (int)ceil(s * 1000.0);
}

#endif
