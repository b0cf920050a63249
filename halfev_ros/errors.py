# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The one base class of the errors a user's input can cause.

Every tool catches :class:`UserError` at its top level, prints the message as
one line on stderr (``<prog>: <message>``) and exits with status 2. The
message names the file, key, topic or argument and says what was expected.
"""


class UserError(Exception):
    """Bad input (file, parameter, argument, log): one line for the user, exit status 2."""

    exit_code = 2


# Exit status of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130
