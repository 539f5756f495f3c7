#!/bin/sh
# Writes the ACL file from the environment, then starts Redis. The password never appears on a command line:
#   NECKHEAD_REDIS_USER (default neckhead), NECKHEAD_REDIS_PASSWORD (required, at least 16 characters).
# The app's user may do what Celery, kombu and the farm need; the admin commands (CONFIG, SHUTDOWN, ACL, DEBUG,
# FLUSHALL, ...) are not for it. The `default` user is off, so a client without credentials gets nothing.
set -eu
user="${NECKHEAD_REDIS_USER:-neckhead}"
password="${NECKHEAD_REDIS_PASSWORD:-}"
if [ "${#password}" -lt 16 ]; then
    echo "redis-entrypoint: NECKHEAD_REDIS_PASSWORD must be set to at least 16 random characters" >&2
    exit 1
fi
acl_dir="${NECKHEAD_REDIS_ACL_DIR:-/run/redis}"
mkdir -p "$acl_dir"
umask 077
printf 'user default off\nuser %s on >%s ~* &* +@all -@admin -@dangerous +info +client|setname +client|id +client|info +client|list\n' \
    "$user" "$password" > "$acl_dir/users.acl"
exec redis-server "${NECKHEAD_REDIS_CONF:-/usr/local/etc/redis/redis.conf}" --aclfile "$acl_dir/users.acl" "$@"
