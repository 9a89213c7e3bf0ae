"""The OpenAPI ``operationId``s: readable camelCase names, unique, and stable (listed here)."""

from __future__ import annotations

import json
import re

from service.openapi import generate

# The contract: a generated client's method names. Renaming one breaks every such client, so
# a change here must be deliberate.
EXPECTED = {
    ("get", "/healthz"): "getHealth",
    ("get", "/metrics"): "getMetrics",
    ("get", "/v1/datasets"): "listDatasets",
    ("post", "/v1/datasets"): "createDataset",
    ("get", "/v1/datasets/{dataset_id}"): "getDataset",
    ("delete", "/v1/datasets/{dataset_id}"): "deleteDataset",
    ("get", "/v1/datasets/{dataset_id}/preview"): "previewDataset",
    ("get", "/v1/datasets/{dataset_id}/table"): "getDatasetTable",
    ("post", "/v1/datasets/{dataset_id}/parts"): "appendDatasetPart",
    ("post", "/v1/partitioned-datasets"): "registerPartitionedDataset",
    ("get", "/v1/jobs"): "listJobs",
    ("get", "/v1/jobs/{job_id}"): "getJob",
    ("delete", "/v1/jobs/{job_id}"): "cancelJob",
    ("get", "/v1/models"): "listModels",
    ("post", "/v1/models"): "createModel",
    ("get", "/v1/models/{model_id}"): "getModel",
    ("delete", "/v1/models/{model_id}"): "deleteModel",
    ("get", "/v1/models/{model_id}/coverage"): "getModelCoverage",
    ("get", "/v1/policies"): "listPolicies",
    ("post", "/v1/policies"): "createPolicy",
    ("get", "/v1/policies/{policy_id}"): "getPolicyReport",
    ("delete", "/v1/policies/{policy_id}"): "deletePolicy",
    ("post", "/v1/policies/{policy_id}/act"): "actOnPolicy",
    ("get", "/v1/policies/{policy_id}/report.html"): "getPolicyReportHtml",
    ("get", "/v1/policies/{policy_id}/status"): "getPolicyStatus",
    ("get", "/v1/policies/{policy_id}/table"): "getPolicyTable",
}


def test_every_operation_has_its_listed_camel_case_id_and_none_repeats() -> None:
    paths = json.loads(generate())["paths"]
    found = {(m, p): op["operationId"] for p, item in paths.items() for m, op in item.items()}
    assert found == EXPECTED
    assert len(set(found.values())) == len(found)
    assert all(re.fullmatch(r"[a-z]+(?:[A-Z][a-z]*)*", name) for name in found.values())
