"""``/v1/partitioned-datasets``: register log files on shared storage as one dataset.

Its own path, not ``/v1/datasets/register``: that would also be ``/v1/datasets/{dataset_id}``.
The dataset it creates is an ordinary one, served under ``/v1/datasets/{id}``.
"""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from service.convert import dataset_public
from service.deps import ExecutorDep, SettingsDep, StoreDep
from service.locations import ACCEPTED_HEADERS, resource_location
from service.register import RegisterRequest, register_dataset
from service.schemas import DatasetPublic, problem_response

router = APIRouter(prefix="/v1/partitioned-datasets", tags=["datasets"])


@router.post(
    "",
    response_model=DatasetPublic,
    status_code=status.HTTP_202_ACCEPTED,
    responses={
        202: {"headers": ACCEPTED_HEADERS},
        403: problem_response("Registration is off, or a file is outside the allowed folders."),
    },
)
def register_partitioned_dataset(
    body: RegisterRequest,
    response: Response,
    store: StoreDep,
    settings: SettingsDep,
    executor: ExecutorDep,
) -> DatasetPublic:
    """Register log files on the server's shared storage (a glob) as one partitioned dataset."""
    row = register_dataset(body, store=store, settings=settings, executor=executor)
    resource_location(response, row)
    return dataset_public(row)
