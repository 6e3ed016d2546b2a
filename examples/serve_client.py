#!/usr/bin/env python3
"""A minimal client of `pprnet serve` (Python standard library only).

  pprnet serve --model models/washer/model.ckpt --port 8080 &
  examples/serve_client.py --depth scene/depth/x.PNG --camera scene/camera_params.txt \\
      [--empty-bin scene/empty/x.PNG] [--url http://127.0.0.1:8080] [--token-file FILE]

Prints one line per detection (class, score, position in metres). The
request and reply formats: docs/serve.md and docs/serve-api.json.
"""
import argparse
import base64
import json
import sys
import urllib.error
import urllib.request


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--depth", required=True, help="16-bit depth PNG (Siléane encoding)")
    ap.add_argument("--camera", required=True, help="camera_params.txt")
    ap.add_argument("--empty-bin", help="depth PNG of the empty bin (the crop)")
    ap.add_argument("--token-file", help="file whose first line is the bearer token")
    ap.add_argument("--icp", action="store_true")
    a = ap.parse_args()

    body = {
        "depth_png_base64": base64.b64encode(open(a.depth, "rb").read()).decode(),
        "camera_params": open(a.camera).read(),
        "options": {"icp": a.icp},
    }
    if a.empty_bin:
        body["empty_bin_png_base64"] = base64.b64encode(open(a.empty_bin, "rb").read()).decode()
    headers = {"Content-Type": "application/json"}
    if a.token_file:
        headers["Authorization"] = "Bearer " + open(a.token_file).readline().strip()
    req = urllib.request.Request(a.url.rstrip("/") + "/predict", data=json.dumps(body).encode(),
                                 headers=headers, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            reply = json.load(r)
    except urllib.error.HTTPError as e:  # 4xx/5xx: {"error": "..."}
        try:
            msg = json.load(e).get("error", "")
        except ValueError:
            msg = ""
        sys.exit(f"serve_client: HTTP {e.code}: {msg}")
    except urllib.error.URLError as e:
        sys.exit(f"serve_client: cannot reach {a.url}: {e.reason}")
    for w in reply.get("warnings", []):
        print("warning:", w, file=sys.stderr)
    for d in reply["detections"]:
        t = d["t"]
        print(f"{d.get('class_name', '?'):>12}  score {d['score']:.3f}  pick {d.get('pick_rank', -1):>2}  "
              f"t = ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m")
    print(f"{len(reply['detections'])} detections in {reply['timings_ms']['end_to_end_ms']:.0f} ms")


if __name__ == "__main__":
    main()
