"""The web pages, the event streams and the offline documentation (service.web, events, docs).

TestClient for the pages, a real uvicorn server (in a thread) and an in-process worker for the
event streams, read with httpx and with curl as a user would.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import threading
import warnings
from pathlib import Path

import httpx
import pytest
from service_helpers import fast_settings, submit, wait_status
from web_helpers import read_events, threaded_server, with_csrf

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from service.app import create_app
from service.worker import JobWorker

HOSTILE = '<script>alert("x")</script><img src=x onerror=alert(1)>'


def small_study(label: str = "s0") -> dict:
    return {
        "name": "web-study",
        "base": {"problem": "reconstruction"},
        "values": [16, 24],
        "series": [{"label": label, "overrides": {}}],
    }


@pytest.fixture
def settings(tmp_path: Path):
    return fast_settings(tmp_path / "data")


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


def run_queue(settings, jobs: int = 1) -> None:
    """Run queued jobs in this process (one worker, no subprocess)."""
    w = JobWorker(settings)
    assert w.loop(max_jobs=jobs) == jobs


def test_a_browser_is_sent_to_the_pages_and_curl_keeps_the_json(client) -> None:
    html = {"Accept": "text/html,application/xhtml+xml"}
    r = client.get("/", headers=html, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/ui/"
    assert client.get("/").json()["title"] == "wenosph job service"
    assert client.get("/?f=json", headers={"Accept": "text/html"}).status_code == 200
    page = client.get("/ui/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "No jobs" in page.text


def test_pages_escape_everything_a_user_wrote(client, settings) -> None:
    job = submit(client, "study", small_study(HOSTILE))
    run_queue(settings)
    assert wait_status(client, job["jobID"])["status"] == "successful"
    for url in ("/ui/", f"/ui/jobs/{job['jobID']}"):
        text = client.get(url).text
        assert "<script>alert" not in text and "<img src=x" not in text, url
    page = client.get(f"/ui/jobs/{job['jobID']}").text
    assert "&lt;script&gt;alert(&#34;x&#34;)&lt;/script&gt;" in page  # the spec and the table
    assert f'src="/ui/jobs/{job["jobID"]}/files/convergence.png"' in page
    # a rejected value is shown back in its field, escaped, with the engine's message beside it
    r = client.post(
        "/ui/processes/vortex", data=with_csrf(client, {"name": '"><script>x()</script>'})
    )
    assert r.status_code == 422
    assert "<script>x()" not in r.text and "&#34;&gt;&lt;script&gt;x()" in r.text
    assert re.search(r'id="error-name">String should match pattern', r.text)


def field_error(html: str, name: str) -> str | None:
    """The error shown inside the field's own block of the form."""
    block = re.search(
        rf'<div class="field invalid" id="field-{name}"[^>]*>(.*?)</div>', html, flags=re.S
    )
    if block is None:
        return None
    m = re.search(rf'<span class="error" id="error-{name}">([^<]*)</span>', block.group(1))
    return m.group(1) if m else None


def test_forms_come_from_the_input_schema(client) -> None:
    procs = client.get("/ui/processes").text
    for p in ("vortex", "reconstruction", "acoustic_pulse", "study"):
        assert f'href="/ui/processes/{p}"' in procs
    form = client.get("/ui/processes/vortex").text
    # defaults filled in: enum as a select, numbers, the output times as a list
    assert re.search(r'<option value="weno" selected>weno</option>', form)
    assert re.search(r'id="in-cfl" name="cfl" value="0.2"', form)
    assert re.search(r'id="in-tensile" name="tensile"[^>]*>\s*<option value="true" selected>', form)
    assert "(&gt;= 0.0001, &lt;= 1)" in form  # the allowed range beside the field
    study = client.get("/ui/processes/study").text
    assert '<textarea id="in-base" name="base"' in study


def test_form_errors_are_shown_next_to_their_fields(client) -> None:
    r = client.post(
        "/ui/processes/vortex",
        data=with_csrf(client, {"resolution": "2", "cfl": "2", "outputs": "0.37"}),
    )
    assert r.status_code == 422
    assert "greater than or equal to 4" in field_error(r.text, "resolution")
    assert "less than or equal to 1" in field_error(r.text, "cfl")
    assert field_error(r.text, "scheme") is None
    assert 'value="2"' in r.text  # what the user typed stays in the field
    r = client.post(
        "/ui/processes/study", data=with_csrf(client, {"base": "{not json", "values": "16, 24"})
    )
    assert r.status_code == 422 and "not valid JSON" in field_error(r.text, "base")
    r = client.post(
        "/ui/processes/study", data=with_csrf(client, {"base": '{"problem": "reconstruction"}'})
    )
    assert r.status_code == 422 and field_error(r.text, "values")
    # the size budget is a field error too
    r = client.post(
        "/ui/processes/vortex", data=with_csrf(client, {"resolution": "1000", "outputs": "0.37"})
    )
    assert r.status_code == 422 and "exceeds the limit" in field_error(r.text, "resolution")


def _field_block(html: str, name: str) -> str:
    m = re.search(rf'<div class="field[^"]*" id="field-{name}"[^>]*>', html)
    assert m, name
    return m.group(0)


def test_form_is_laid_out_from_the_schema(client) -> None:
    """Required inputs first, then the schema's sections (x-group) with advanced folded away;
    labels are the schema's titles with its units (x-unit), the help its descriptions; every
    input's condition (x-when) is the schema's, and the ones that do not apply to the values
    shown are hidden: checked against the schema for every process, not against key names."""
    from engine import case_schema
    from service.schemas import inline_refs
    from service.web import GROUPS

    for process in client.app.state.processes:
        page = client.get(f"/ui/processes/{process}").text
        props = inline_refs(case_schema(process))["properties"]
        required = set(inline_refs(case_schema(process)).get("required", []))
        order = [m for m in re.findall(r'id="field-(\w+)"', page)]
        assert set(order) == set(props) - {"problem"}, process
        sections = re.findall(r'id="group-(\w+)"', page)
        assert sections == [g for g in GROUPS if g in sections], (process, sections)
        rank = {g: k for k, g in enumerate(GROUPS)}
        groups = [
            "required" if n in required and "default" not in props[n] else props[n]["x-group"]
            for n in order
        ]
        assert [rank[g] for g in groups] == sorted(rank[g] for g in groups), (process, groups)
        if "advanced" in sections:
            assert re.search(r'<details class="group advanced" id="group-advanced">', page)
        for name in order:
            p = props[name]
            block = _field_block(page, name)
            label = re.search(rf'<label for="in-{name}">(.*?)</label>', page, re.S).group(1)
            assert label.startswith(p["title"]), (process, name, label)
            if "x-unit" in p:
                assert f'<span class="unit">({p["x-unit"]})</span>' in label
            when = p.get("x-when")
            if when:
                assert json.loads(
                    block.split('data-when="')[1].split('"')[0].replace("&#34;", '"')
                ) == {k: [str(v) for v in vs] for k, vs in when.items()}
            else:
                assert "data-when" not in block and " hidden" not in block, (process, name)
    vortex = client.get("/ui/processes/vortex").text
    # the one required input comes first, with its title and the help from the description
    assert vortex.index('id="field-resolution"') < vortex.index('id="field-scheme"')
    assert "Resolution R/dx" in vortex and "particles across the domain" in vortex
    assert '<span class="unit">(m/s)</span>' in vortex  # the speed of sound's unit
    # the defaults (RSPH with WENO): standard SPH's and MUSCL's inputs hidden, WENO's shown
    for hidden in ("alpha", "tensile", "limiter", "weno_sensor", "regularisation"):
        assert " hidden" in _field_block(vortex, hidden), hidden
    for shown in ("reconstruction", "fit", "degree", "weno_stencils", "transport"):
        assert " hidden" not in _field_block(vortex, shown), shown


def test_form_reports_every_error_at_once_and_submits_nothing(client) -> None:
    data = {
        "resolution": "2",
        "cfl": "2",
        "weno_power": "99",
        "outputs": "0.1, x",
        "name": "kept-as-typed",
    }
    r = client.post("/ui/processes/vortex", data=with_csrf(client, data))
    assert r.status_code == 422
    summary = re.search(
        r'<div class="errors" role="alert" id="errors"[^>]*>(.*?)</div>', r.text, re.S
    )
    assert summary, r.text[:2000]
    links = re.findall(r'<a href="#in-(\w+)">', summary.group(1))
    assert set(links) == {"resolution", "cfl", "weno_power", "outputs"}, links
    assert "4 problems" in summary.group(1)
    for name in links:  # each field marked, with its message beside it
        assert field_error(r.text, name), name
        assert re.search(rf'id="in-{name}"[^>]*aria-invalid="true"', r.text), name
    # the advanced section opens when one of its inputs is wrong; what was typed stays
    assert '<details class="group advanced" id="group-advanced" open>' in r.text
    assert 'value="kept-as-typed"' in r.text and 'value="0.1, x"' in r.text
    assert client.get("/jobs").json()["numberMatched"] == 0  # nothing was queued


def test_form_sends_only_the_inputs_that_apply(client) -> None:
    # standard SPH's viscosity does not apply to RSPH: a bad value there is not sent at all
    r = client.post(
        "/ui/processes/vortex",
        data=with_csrf(
            client, {"resolution": "12", "scheme": "rsph", "alpha": "-5", "outputs": "0.05"}
        ),
        follow_redirects=False,
    )
    assert r.status_code == 303, r.text[:3000]
    job_id = r.headers["location"].rsplit("/", 1)[-1]
    spec = json.loads(client.app.state.service.store.get(job_id).spec)
    assert spec["alpha"] == 0.05
    # for standard SPH it applies, and is checked
    r = client.post(
        "/ui/processes/vortex",
        data=with_csrf(
            client, {"resolution": "12", "scheme": "sph", "alpha": "-5", "outputs": "0.05"}
        ),
    )
    assert r.status_code == 422 and "greater than or equal to 0" in field_error(r.text, "alpha")
    assert " hidden" not in _field_block(r.text, "alpha")  # shown for the scheme chosen
    assert " hidden" in _field_block(r.text, "reconstruction")


def test_job_page_groups_the_plots_by_output_time() -> None:
    from service.web import plot_groups

    outputs = {"outputs": [{"t_hat": 0.1}, {"t_hat": 0.2}, {"t_hat": 0.37}]}
    pngs = ["grad_c.png", "grad_c_t0.png", "grad_c_t1.png", "map.png", "map_t0.png", "map_t1.png"]
    groups = plot_groups(sorted(pngs), outputs)
    assert [h for h, _ in groups] == ["t_hat = 0.1", "t_hat = 0.2", "t_hat = 0.37"]
    assert groups[0][1] == [("grad_c_t0.png", "grad_c"), ("map_t0.png", "map")]
    assert groups[2][1] == [("grad_c.png", "grad_c"), ("map.png", "map")]
    # one output time, or a study: one group
    assert plot_groups(["convergence.png"], {"outputs": []}) == [
        ("Plots", [("convergence.png", "convergence")])
    ]


def test_form_submits_a_job(client, settings) -> None:
    r = client.post(
        "/ui/processes/vortex",
        data=with_csrf(
            client, {"name": "vortex12", "resolution": "12", "outputs": "0.05, 0.1", "degree": "3"}
        ),
        follow_redirects=False,
    )
    assert r.status_code == 303, r.text
    job_id = r.headers["location"].rsplit("/", 1)[-1]
    info = client.get(f"/jobs/{job_id}").json()
    assert info["name"] == "vortex12" and info["status"] == "accepted"
    spec = json.loads(client.app.state.service.store.get(job_id).spec)
    assert spec["resolution"] == 12 and spec["outputs"] == [0.05, 0.1] and spec["cfl"] == 0.2
    assert spec["degree"] == 3  # a numeric choice stays a number (the select sends text)
    page = client.get(f"/ui/jobs/{job_id}").text
    assert f'data-events="/jobs/{job_id}/events"' in page and "Dismiss (stop it)" in page
    assert "data-confirm=" in page  # the page's script asks before dismissing
    # without the script, the server asks on a page of its own; nothing is dismissed yet
    r = client.post(f"/ui/jobs/{job_id}/dismiss", data=with_csrf(client), follow_redirects=False)
    assert r.status_code == 200 and 'name="confirm" value="yes"' in r.text
    assert client.get(f"/jobs/{job_id}").json()["status"] == "accepted"
    # confirmed: back to the job, now dismissed
    r = client.post(
        f"/ui/jobs/{job_id}/dismiss",
        data=with_csrf(client, {"confirm": "yes"}),
        follow_redirects=False,
    )
    assert r.status_code == 303
    assert client.get(f"/jobs/{job_id}").json()["status"] == "dismissed"
    # another site's form cannot dismiss or submit
    evil = {"Origin": "http://attacker.example"}
    assert client.post(f"/ui/jobs/{job_id}/dismiss", headers=evil).status_code == 403
    assert client.post("/ui/processes/vortex", headers=evil).status_code == 403


def test_job_list_filters_and_pages(client) -> None:
    for k in range(23):
        submit(client, "reconstruction", {"name": f"r{k}", "n": 16 + k})
    submit(client, "vortex", {"name": "v0", "resolution": 12, "outputs": [0.05]})
    page = client.get("/ui/").text
    assert page.count("<tr data-job=") == 20 and "jobs 1&ndash;20 of 24" in page
    assert 'rel="next"' in page and 'rel="prev"' not in page
    page2 = client.get("/ui/?offset=20").text
    assert page2.count("<tr data-job=") == 4 and 'rel="prev"' in page2
    only = client.get("/ui/?process=vortex").text
    assert only.count("<tr data-job=") == 1 and ">v0<" in only
    assert "processID=vortex" in only  # the live stream has the same filter
    none = client.get("/ui/?status=failed").text
    assert "No jobs match these filters" in none
    assert "<progress" in page and 'data-events="/jobs/events?since=' in page


def test_token_login_cookie_and_bearer(tmp_path: Path) -> None:
    settings = fast_settings(tmp_path / "data", token="s3cret-token")
    with TestClient(create_app(settings)) as c:
        r = c.get("/ui/jobs/x", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/ui/login?next=%2Fui%2Fjobs%2Fx"
        assert (
            c.get("/docs", headers={"Accept": "text/html"}, follow_redirects=False)
            .headers["location"]
            .startswith("/ui/login")
        )
        assert c.get("/openapi.json").status_code == 401
        assert c.get("/jobs/events").status_code == 401
        # the assets of the documentation are public: they are the libraries
        assert c.get("/docs/static/swagger-ui-bundle.js").status_code == 200
        bad = c.post("/ui/login", data=with_csrf(c, {"token": "wrong", "next": "/ui/"}))
        assert bad.status_code == 401 and "wrong token" in bad.text
        r = c.post(
            "/ui/login",
            data=with_csrf(c, {"token": "s3cret-token", "next": "//evil/"}),
            follow_redirects=False,
        )
        assert r.status_code == 303 and r.headers["location"] == "/ui/"  # never another site
        cookie = r.headers["set-cookie"]
        assert "HttpOnly" in cookie and "SameSite=strict" in cookie.replace("Strict", "strict")
        assert "s3cret-token" not in cookie
        assert c.get("/ui/").status_code == 200
        assert c.get("/openapi.json").status_code == 200
        assert "Log out" in c.get("/ui/").text
        # the JSON API itself still wants the bearer header, never the cookie
        assert c.get("/jobs").status_code == 401
        assert c.get("/jobs", headers={"Authorization": "Bearer s3cret-token"}).status_code == 200
        c.post("/ui/logout", data=with_csrf(c))
        assert c.get("/ui/", follow_redirects=False).status_code == 303
        # the bearer header opens the pages and the documentation too
        hdr = {"Authorization": "Bearer s3cret-token"}
        assert c.get("/docs", headers=hdr).status_code == 200
        assert c.get("/ui/", headers=hdr).status_code == 200


def local_urls_only(html: str) -> list[str]:
    return [
        u
        for u in re.findall(r'(?:src|href|url)\s*[=:]\s*["\']([^"\']+)["\']', html)
        if re.match(r"(https?:)?//", u) and not u.startswith("http://testserver/")
    ]


def test_docs_work_offline(client) -> None:
    for page in ("/docs", "/redoc"):
        html = client.get(page).text
        assert local_urls_only(html) == [], page
        assert "fonts.googleapis" not in html
        for asset in re.findall(r"http://testserver(/docs/static/[\w.-]+)", html):
            r = client.get(asset)
            assert r.status_code == 200 and len(r.content) > 1000, asset
    assert "SwaggerUIBundle" in client.get("/docs/static/swagger-ui-bundle.js").text
    for page in ("/ui/", "/ui/processes/vortex"):
        assert local_urls_only(client.get(page).text) == [], page


def test_openapi_declares_problem_responses_and_security_only_with_a_token(tmp_path) -> None:
    def doc(**over):
        with TestClient(create_app(fast_settings(tmp_path / "d", **over))) as c:
            h = {"Authorization": "Bearer t0k"} if over else {}
            return c.get("/openapi.json", headers=h).json()

    def problem(op, code):
        content = op["responses"][code]["content"]
        assert list(content) == ["application/problem+json"], (code, content)
        return content["application/problem+json"]["schema"]["$ref"]

    open_ = doc()
    assert "securitySchemes" not in open_["components"]
    assert "Problem" in open_["components"]["schemas"]
    assert "HTTPValidationError" not in open_["components"]["schemas"]
    execute = open_["paths"]["/processes/vortex/execution"]["post"]
    for code in ("413", "422", "503"):
        assert problem(execute, code) == "#/components/schemas/Problem"
    assert problem(open_["paths"]["/jobs/{job_id}"]["get"], "404")
    assert problem(open_["paths"]["/jobs"]["get"], "422")
    assert "/jobs/{job_id}/events" in open_["paths"] and "/jobs/events" in open_["paths"]
    for path in open_["paths"].values():
        for op in path.values():
            assert "security" not in op and "401" not in op["responses"]

    locked = doc(token="t0k")
    assert locked["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"
    for url, path in locked["paths"].items():
        for op in path.values():
            if url == "/health":
                assert "security" not in op and "401" not in op["responses"]
            else:
                assert op["security"] == [{"HTTPBearer": []}], url
                assert problem(op, "401")


def test_event_streams_with_httpx_and_curl(settings) -> None:
    app = create_app(settings)
    with threaded_server(app) as base, httpx.Client(base_url=base, timeout=60) as c:
        listing: list = []
        ready = threading.Event()

        def watch_list() -> None:
            with c.stream("GET", "/jobs/events?processID=study") as r:
                assert r.headers["content-type"].startswith("text/event-stream")
                ready.set()
                listing.extend(read_events(r, lambda e, d: e == "status" and '"successful"' in d))

        t = threading.Thread(target=watch_list)
        t.start()
        assert ready.wait(30)
        job = submit(c, "study", small_study())
        worker = threading.Thread(target=run_queue, args=(settings,))
        worker.start()
        with c.stream("GET", f"/jobs/{job['jobID']}/events") as r:
            events = read_events(r, lambda e, d: False)  # until the server closes the stream
        worker.join(120)
        t.join(60)
        kinds = [e for e, _ in events]
        assert kinds[-1] == "end" and set(kinds[:-1]) == {"status"}
        states = [json.loads(d) for e, d in events if e == "status"]
        progress = [s["progress"] for s in states]
        assert progress == sorted(progress) and progress[-1] == 100
        assert states[-1]["status"] == "successful" and "running" in {s["status"] for s in states}
        assert all(s["jobID"] == job["jobID"] for s in states)
        assert listing and json.loads(listing[-1][1])["jobID"] == job["jobID"]
        # a finished job's stream: its status once, then the end
        if shutil.which("curl"):
            out = subprocess.run(
                ["curl", "-sN", "--max-time", "30", f"{base}/jobs/{job['jobID']}/events"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            assert out.count("event: status") == 1 and "event: end" in out
            assert '"progress":100' in out
        assert c.get("/jobs/nope/events").status_code == 404


def test_serve_stops_promptly_with_an_event_stream_open(tmp_path: Path) -> None:
    """An open stream does not hold `wenosph serve` on SIGTERM (uvicorn's graceful timeout)."""
    import signal
    import sys
    import time

    from service_helpers import ROOT, worker_env
    from web_helpers import free_port, wait_http

    port = free_port()
    env = worker_env(fast_settings(tmp_path / "data"), WENOSPH_WORKERS="0")
    env["WENOSPH_HOST"], env["WENOSPH_PORT"] = "127.0.0.1", str(port)
    p = subprocess.Popen([sys.executable, "-m", "wenosph", "serve"], env=env, cwd=ROOT)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_http(base + "/health", proc=p)
        opened = threading.Event()

        def listen() -> None:
            try:
                with httpx.stream("GET", base + "/jobs/events", timeout=60) as r:
                    opened.set()
                    for _ in r.iter_lines():
                        pass
            except httpx.HTTPError:
                pass

        t = threading.Thread(target=listen, daemon=True)
        t.start()
        assert opened.wait(30)
        time.sleep(0.5)
        p.send_signal(signal.SIGTERM)
        assert p.wait(30) == 0  # not blocked by the stream, which the server closes
        t.join(10)
        assert not t.is_alive()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
