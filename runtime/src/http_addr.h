/* The live view's listen address: "PORT" (loopback), "A.B.C.D:PORT" (IPv4; "localhost" is
 * 127.0.0.1) or "[IPV6]:PORT" ("[::]:PORT" takes IPv4 too, "[::1]:PORT" is loopback).
 * Header-only, so config.c can check [http] listen without linking the server.
 * Port 0 asks the kernel for a free port (the runtime prints the one it got). */
#ifndef FTEDGE_HTTP_ADDR_H
#define FTEDGE_HTTP_ADDR_H

#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

typedef struct {
    struct sockaddr_storage sa; /* sockaddr_in or sockaddr_in6, port set */
    socklen_t sa_len;
    uint16_t port;
    bool loopback;   /* 127.0.0.0/8 or ::1 (also as ::ffff:127.x): no token needed */
} ft_listen_addr;

/* true when s is a valid address; *out filled. */
static inline bool ft_listen_parse(const char *s, ft_listen_addr *out)
{
    char host[64] = "127.0.0.1";
    const char *port = s;
    bool v6 = s[0] == '[';
    if (v6) {
        const char *close = strchr(s, ']');
        size_t len = close ? (size_t)(close - s - 1) : 0;
        if (!close || close[1] != ':' || len == 0 || len >= sizeof host) return false;
        memcpy(host, s + 1, len);
        host[len] = '\0';
        port = close + 2;
    } else if (strchr(s, ':')) {
        const char *colon = strrchr(s, ':');
        size_t len = (size_t)(colon - s);
        if (len == 0 || len >= sizeof host) return false;
        memcpy(host, s, len);
        host[len] = '\0';
        if (strcmp(host, "localhost") == 0) strcpy(host, "127.0.0.1");
        port = colon + 1;
    }
    if (!*port || strlen(port) > 5) return false;
    for (const char *p = port; *p; p++)
        if (*p < '0' || *p > '9') return false;
    long v = strtol(port, NULL, 10);
    if (v > 65535) return false;
    memset(out, 0, sizeof *out);
    out->port = (uint16_t)v;
    if (v6) {
        struct sockaddr_in6 *a6 = (struct sockaddr_in6 *)&out->sa;
        if (inet_pton(AF_INET6, host, &a6->sin6_addr) != 1) return false;
        a6->sin6_family = AF_INET6;
        a6->sin6_port = htons(out->port);
        out->sa_len = sizeof *a6;
        const uint8_t *b = a6->sin6_addr.s6_addr;
        out->loopback = IN6_IS_ADDR_LOOPBACK(&a6->sin6_addr) || (IN6_IS_ADDR_V4MAPPED(&a6->sin6_addr) && b[12] == 127);
    } else {
        struct sockaddr_in *a4 = (struct sockaddr_in *)&out->sa;
        if (inet_pton(AF_INET, host, &a4->sin_addr) != 1) return false;
        a4->sin_family = AF_INET;
        a4->sin_port = htons(out->port);
        out->sa_len = sizeof *a4;
        out->loopback = (ntohl(a4->sin_addr.s_addr) >> 24) == 127;
    }
    return true;
}

#endif
