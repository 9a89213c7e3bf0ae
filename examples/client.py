"""The whole SigmaQ flow over HTTP with httpx, on the paper's Table 1 data.

Upload the log, fit a model, solve a ξ = 1 policy, read its report and table, ask it for
actions, then delete everything again. Work that runs as a job is followed through the
answer's ``Location``, as often as its ``Retry-After`` asks. Run it against a running service
(``make serve``):

    .venv/bin/python examples/client.py [--url http://127.0.0.1:8000] [--api-key KEY]
"""

from __future__ import annotations

import argparse
import email.utils
import json
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import httpx

EXAMPLES = Path(__file__).resolve().parent


# A service that sends no Retry-After (or an unusable one) is asked again after this long;
# a very long Retry-After is cut to the longest pause, so that the timeout still applies.
DEFAULT_PAUSE_S = 1.0
LONGEST_PAUSE_S = 30.0


def pause(response: httpx.Response) -> float:
    """Seconds to wait before asking again, from the answer's ``Retry-After`` (RFC 9110).

    The API sends whole seconds; the HTTP-date form is honoured too.
    """
    value = response.headers.get("Retry-After")
    if value is None:
        return DEFAULT_PAUSE_S
    try:
        seconds = float(value)
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(value)
        except (TypeError, ValueError):
            return DEFAULT_PAUSE_S
        seconds = (when - datetime.now(UTC)).total_seconds()
    return min(max(seconds, 0.0), LONGEST_PAUSE_S)


def wait(client: httpx.Client, accepted: httpx.Response, timeout: float = 120.0) -> None:
    """Follow a 202 answer to its job until the job succeeds; raise if it fails or times out.

    The job is at the answer's ``Location``; every look waits as long as the previous answer's
    ``Retry-After`` says.
    """
    location = accepted.headers["Location"]
    deadline = time.monotonic() + timeout
    answer = accepted
    while time.monotonic() < deadline:
        time.sleep(pause(answer))
        answer = client.get(location).raise_for_status()
        job = answer.json()
        if job["status"] == "succeeded":
            return
        if job["status"] in ("failed", "cancelled"):
            msg = f"job {job['id']} ended {job['status']}: {job['error']}"
            raise RuntimeError(msg)
    msg = f"the job at {location} did not finish within {timeout} s"
    raise TimeoutError(msg)


def ready(client: httpx.Client, response: httpx.Response) -> dict[str, Any]:
    """The resource of a 201 answer, or of a 202 answer once its job has succeeded."""
    body: dict[str, Any] = response.raise_for_status().json()
    if response.status_code == 202:
        wait(client, response)
    return body


def run(client: httpx.Client, out: TextIO = sys.stdout) -> dict[str, Any]:
    """Run the flow with ``client`` (its base URL is the service); return the ξ = 1 report.

    Writes the headline figures, the policy table (CSV) and the suggested actions to ``out``.
    """
    spec = json.loads((EXAMPLES / "table1.json").read_text())
    with (EXAMPLES / "table1.csv").open("rb") as log:
        files = {"file": ("table1.csv", log, "text/csv")}
        answer = client.post("/v1/datasets", files=files, data={"spec": json.dumps(spec["log"])})
    dataset = ready(client, answer)
    model_request = {"dataset_id": dataset["id"], **{k: spec[k] for k in ("grid", "estimator")}}
    model = ready(client, client.post("/v1/models", json=model_request))
    policy = ready(
        client, client.post("/v1/policies", json={"model_id": model["id"], **spec["solve"]})
    )
    report: dict[str, Any] = client.get(f"/v1/policies/{policy['id']}").raise_for_status().json()
    summary = report["solutions"][0]["summary"]
    solved = summary["solved"]
    out.write(
        f"guaranteed start value {solved['guaranteed']:.4g} at ξ = {summary['xi']:g}, expected "
        f"{solved['expected']:.4g} ({summary['evaluation']} evaluation)\n"
    )
    out.write(client.get(f"/v1/policies/{policy['id']}/table", params={"format": "csv"}).text)
    acts = client.post(f"/v1/policies/{policy['id']}/act", json={"states": [[1], [2]]})
    for act in acts.raise_for_status().json()["data"]:
        out.write(f"state {act['state']}: π = {act['probs']}, action {act['action_value']:g}\n")
    client.delete(f"/v1/datasets/{dataset['id']}", params={"cascade": "true"}).raise_for_status()
    return report


def main() -> None:
    """Parse the command line and run the flow against the service it names."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000", help="the service's base URL")
    parser.add_argument("--api-key", help="an API key, if the service has SIGMAQ_API_KEYS set")
    args = parser.parse_args()
    headers = {"Authorization": f"Bearer {args.api_key}"} if args.api_key else {}
    with httpx.Client(base_url=args.url, headers=headers, timeout=30.0) as client:
        run(client)


if __name__ == "__main__":
    main()
