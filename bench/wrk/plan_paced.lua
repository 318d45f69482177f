-- wrk script for the overload check (tests/hardening/overload.sh): the
-- paper's first planning step (plan.lua's request), each connection pausing
-- on average PACE_MS milliseconds before each request, so that C connections
-- offer about C * 1000 / (PACE_MS + latency) requests a second. Counts the
-- responses by status and prints them as "status <code> <count>" lines,
-- with the Retry-After header seen on refusals.
--
-- Environment: PACE_MS (default 0: back to back), EFEPLAN_API_KEY, BODY_FILE
-- (a file whose JSON replaces plan.lua's body; overload.sh writes one with a
-- longer horizon).

local pace = tonumber(os.getenv("PACE_MS") or "0")
local threads = {}

-- The request (method, headers, the paper's body) is plan.lua's, beside this file.
local here = debug.getinfo(1, "S").source:match("^@(.*/)") or "./"
dofile(here .. "plan.lua")
local body_file = os.getenv("BODY_FILE")
if body_file ~= nil and body_file ~= "" then
  local f = assert(io.open(body_file, "rb"))
  wrk.body = f:read("*a")
  f:close()
end

function setup(thread)
  table.insert(threads, thread)
end

function init(args)
  math.randomseed(os.time() + tonumber(tostring({}):match("0x(%x+)") or "0", 16) % 100000)
  counts = {}
  retry_after = ""
end

-- Each pause is drawn from an exponential distribution with mean PACE_MS:
-- the connections' requests then form a Poisson stream. A fixed pause would
-- let the connections fall into step (all refused at once, all back at once
-- PACE_MS later), offering bursts with idle gaps between them instead of a
-- steady rate.
function delay()
  if pace <= 0 then return 0 end
  return math.floor(-pace * math.log(1 - math.random()) + 0.5)
end

function response(status, headers, body)
  counts[status] = (counts[status] or 0) + 1
  if status == 503 and headers["Retry-After"] ~= nil then
    retry_after = headers["Retry-After"]
  end
end

function done(summary, latency, requests)
  local total = {}
  local ra = ""
  for _, t in ipairs(threads) do
    local c = t:get("counts")
    for status, n in pairs(c) do
      total[status] = (total[status] or 0) + n
    end
    local r = t:get("retry_after")
    if r ~= nil and r ~= "" then ra = r end
  end
  for status, n in pairs(total) do
    io.write(string.format("status %d %d\n", status, n))
  end
  io.write(string.format("retry_after %s\n", ra == "" and "-" or ra))
  io.write(string.format("socket_errors connect %d read %d write %d timeout %d\n",
    summary.errors.connect, summary.errors.read, summary.errors.write, summary.errors.timeout))
end
