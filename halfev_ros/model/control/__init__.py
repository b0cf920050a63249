# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
