"""One router per resource (``APIRouter(prefix=..., tags=[...])``), with thin handlers."""
