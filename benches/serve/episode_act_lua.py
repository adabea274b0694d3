"""Makes the episodes that the episode-act runs take in turn, and wrk's script
for them: `python3 episode_act_lua.py URL N OUT BODY` creates N episodes
(POST /v1/episodes, budget 0.2) on one keep-alive connection and writes to
OUT a Lua script whose requests are POST /v1/episodes/{id}/act with BODY,
one id after the other. wrk's done() is appended by run.sh."""
import http.client, json, sys, urllib.parse
url, n, out, body = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
u = urllib.parse.urlsplit(url)
c = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
ids = []
for _ in range(n):
    c.request("POST", "/v1/episodes", body='{"budget": 0.2}', headers={"Content-Type": "application/json"})
    r = c.getresponse()
    answer = r.read()
    if r.status != 201:
        sys.exit(f"POST /v1/episodes answered {r.status}: {answer!r}")
    ids.append(json.loads(answer)["episode_id"])
with open(out, "w") as f:
    f.write("local ids = {\n" + "".join(f'  "{i}",\n' for i in ids) + "}\n")
    # Every request is formatted once, up front: formatting one per call
    # costs wrk more than the server's answer and would measure the client.
    f.write(f"""local body = '{body}'
local headers = {{["Content-Type"] = "application/json"}}
local requests = {{}}
local i = 0
init = function()
  for k, id in ipairs(ids) do
    requests[k] = wrk.format("POST", "/v1/episodes/" .. id .. "/act", headers, body)
  end
end
request = function()
  i = i % #requests + 1
  return requests[i]
end
""")
print(f"{len(ids)} episodes made")
