"""Creates episodes to abandon them, for the memory part:
`python3 create_episodes.py URL N FIRST_OUT` sends POST /v1/episodes N times,
pipelined (HTTP/1.1) on 4 connections in batches of 256 each, checks that
every answer is a 201, and writes the first episode's id to FIRST_OUT."""
import socket, sys, urllib.parse
url, n, first_out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
u = urllib.parse.urlsplit(url)
body = b'{"budget": 0.2}'
req = (b"POST /v1/episodes HTTP/1.1\r\nHost: bench\r\nContent-Type: application/json\r\n"
       b"Content-Length: %d\r\n\r\n" % len(body)) + body
conns = [socket.create_connection((u.hostname, u.port), timeout=30) for _ in range(4)]
left, first, batch = n, None, 256
while left:
    sent = []
    for c in conns:
        k = min(batch, left)
        if k:
            c.sendall(req * k)
            sent.append((c, k))
            left -= k
    for c, k in sent:
        buf = b""
        while buf.count(b"HTTP/1.1 ") < k or not buf.endswith(b"}"):
            chunk = c.recv(1 << 20)
            if not chunk:
                sys.exit("the server closed the connection")
            buf += chunk
        if buf.count(b"HTTP/1.1 201 ") != k:
            sys.exit("POST /v1/episodes: not all 201: " + buf.split(b"HTTP/1.1 ")[1][:300].decode())
        if first is None:
            first = buf.split(b'"episode_id":"')[1].split(b'"')[0].decode()
open(first_out, "w").write(first)
