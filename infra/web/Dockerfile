# syntax=docker/dockerfile:1
# The web front: the Vite build (viewer at /, dashboard at /console) served by nginx, which also reverse-proxies
# the services under one origin: /api/sim/ (HTTP + WebSocket), /api/console/ (REST + SSE), /api/inference/.
#   docker build -f infra/web/Dockerfile -t neckhead-web .
FROM node:20-alpine AS build
WORKDIR /src/web
COPY web/package.json web/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY web ./
RUN npm run build

# nginx-unprivileged: nginx as a non-root user on port 8080; its entrypoint renders /etc/nginx/templates/*.template
# with the environment (the upstreams) and, with NGINX_ENTRYPOINT_LOCAL_RESOLVERS=1, the resolver of the
# container (Docker's DNS, or the cluster's), so an upstream that restarts on a new address is found again.
FROM nginxinc/nginx-unprivileged:1.27-alpine AS web
ENV NGINX_ENTRYPOINT_LOCAL_RESOLVERS=1 \
    NECKHEAD_SIM_UPSTREAM=simulation:8100 \
    NECKHEAD_CONSOLE_UPSTREAM=console:8090 \
    NECKHEAD_INFERENCE_UPSTREAM=inference:8000
COPY infra/web/default.conf.template /etc/nginx/templates/default.conf.template
COPY --from=build /src/web/dist /usr/share/nginx/html
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s CMD wget -q -O /dev/null http://127.0.0.1:8080/healthz || exit 1
