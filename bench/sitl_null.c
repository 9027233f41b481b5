/* The cheapest JSON physics backend for ArduPilot SITL (bench/sitl_bench.py): no model at all, it answers
 * every servo packet with one fixed JSON line of a vehicle standing still on its tail (specific force +g
 * along the nose, pitch 90 deg) and the packet's physics time.  What ArduPlane achieves against it is the
 * speed limit of ArduPlane itself on this machine; the FMU bridge is measured against it.
 *
 *     sitl_null PORT SECONDS [SPIN_US]   (serves until the physics time reaches SECONDS, prints packets/s;
 *                                         SPIN_US: spin on non-blocking reads that long before blocking) */
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <errno.h>
#include <sys/socket.h>
#include <time.h>

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: sitl_null PORT SECONDS [SPIN_US]\n");
        return 2;
    }
    int port = atoi(argv[1]);
    double until = atof(argv[2]);
    double spin = argc == 4 ? atof(argv[3]) * 1e-6 : 0.0;
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((unsigned short)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(s, (struct sockaddr *)&a, sizeof a) != 0) {
        perror("bind");
        return 1;
    }
    unsigned char buf[256];
    char reply[512];
    double t = 0.0, wall0 = 0.0;
    uint32_t last = 0;
    long packets = 0;
    int n_reply = 0;
    while (t < until) {
        struct sockaddr_storage peer;
        socklen_t len = sizeof peer;
        ssize_t n = -1;
        double t_spin = spin > 0 ? now() + spin : 0.0;
        while (spin > 0 && (n = recvfrom(s, buf, sizeof buf, MSG_DONTWAIT, (struct sockaddr *)&peer, &len)) < 0 &&
               (errno == EAGAIN || errno == EWOULDBLOCK) && now() < t_spin)
            len = sizeof peer;
        if (n < 0) n = recvfrom(s, buf, sizeof buf, 0, (struct sockaddr *)&peer, &len);
        if (n < 8) continue;
        unsigned rate = (unsigned)buf[2] | ((unsigned)buf[3] << 8);
        uint32_t count = (uint32_t)buf[4] | ((uint32_t)buf[5] << 8) | ((uint32_t)buf[6] << 16) | ((uint32_t)buf[7] << 24);
        if (!packets) wall0 = now();
        if (!packets || count != last) {
            t += 1.0 / (double)(rate ? rate : 1200);
            n_reply = snprintf(reply, sizeof reply,
                               "{\"timestamp\":%.9f,\"imu\":{\"gyro\":[0,0,0],\"accel_body\":[9.81,0,0]},"
                               "\"position\":[0,0,-0.18],\"velocity\":[0,0,0],"
                               "\"quaternion\":[0.70710678,0,0.70710678,0],\"airspeed\":0}\n", t);
        }
        last = count;
        packets++;
        sendto(s, reply, (size_t)n_reply, 0, (struct sockaddr *)&peer, len);
    }
    double wall = now() - wall0;
    printf("%ld packets in %.3f s: %.0f packets/s, %.2f x real time\n", packets, wall, packets / wall, t / wall);
    return 0;
}
