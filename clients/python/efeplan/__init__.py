"""efeplan: a Python client for the efeplan service.

    from efeplan import Client
    with Client("http://127.0.0.1:8080") as api:
        run = api.run(preset="kouw2024", repetitions=10, seed=1)
        print(run["summary"]["EFE2"]["final_distance_mean"])

Standard library only; numpy is used when installed and asked for
(``Client(..., arrays=True)``). See the README section "Python client".
"""

from .arrays import HAVE_NUMPY, to_arrays
from .client import DEFAULT_URL, Client, Response, print_progress
from .errors import (ApiError, BadRequest, Conflict, EfeplanError, ErrorDetail, Forbidden, NotFound,
                     Overloaded, PayloadTooLarge, RunFailed, ServerError, TransportError,
                     Unauthorized, ValidationError, WaitTimeout)

__version__ = "0.1.0"

__all__ = [
    "Client", "Response", "print_progress", "DEFAULT_URL", "to_arrays", "HAVE_NUMPY",
    "EfeplanError", "TransportError", "ErrorDetail", "ApiError", "BadRequest", "Unauthorized",
    "Forbidden", "NotFound", "Conflict", "PayloadTooLarge", "ValidationError", "Overloaded", "ServerError",
    "RunFailed", "WaitTimeout", "__version__",
]
