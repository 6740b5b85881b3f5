/* listen_verdicts: the robodiag daemon's verdicts from shared memory, in C, on iceoryx2's C bindings.
 *
 *   listen_verdicts [PREFIX [COUNT]]
 *
 * Opens "<PREFIX>robodiag/verdicts" in robodiag's runtime directory ($ROBODIAG_RUNTIME_DIR, else
 * $XDG_RUNTIME_DIR/robodiag, else /tmp/robodiag-<uid>) with the file prefix "robodiag_", as the daemon
 * does, and prints one line per verdict: sensor, window, class, belief, alarm level. Stops after COUNT
 * verdicts (default: never) or after 60 s without one. The layout is robodiag_wire.h (generated from
 * the Rust types); a verdict of another wire version is refused.
 *
 * Build (see clients/c/README.md): cc -std=c11 -I clients/c -I <iceoryx2 include> listen_verdicts.c
 * -L <iceoryx2 lib> -liceoryx2_ffi_c
 */
#include "iox2/iceoryx2.h"
#include "robodiag_wire.h"

#include <stdalign.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void runtime_dir(char* out, size_t n) {
    const char* d = getenv("ROBODIAG_RUNTIME_DIR");
    const char* x = getenv("XDG_RUNTIME_DIR");
    if (d && *d) {
        snprintf(out, n, "%s/", d);
    } else if (x && *x) {
        snprintf(out, n, "%s/robodiag/", x);
    } else {
        snprintf(out, n, "/tmp/robodiag-%u/", (unsigned) getuid());
    }
}

/* A NUL-padded name field as a C string (it may fill the field without a NUL). */
static void name_of(const uint8_t* raw, size_t len, char* out) {
    size_t i = 0;
    for (; i < len && raw[i]; i++) {
        out[i] = (char) raw[i];
    }
    out[i] = 0;
}

int main(int argc, char** argv) {
    const char* prefix = argc > 1 ? argv[1] : "";
    long count = argc > 2 ? atol(argv[2]) : -1;
    static const char* levels[] = { "ok", "warn", "error", "stale" };
    int rc = 1;
    iox2_set_log_level_from_env_or(iox2_log_level_e_ERROR);

    char root[4096];
    runtime_dir(root, sizeof root);
    iox2_config_h config = NULL;
    if (iox2_config_default(NULL, &config) != IOX2_OK
        || iox2_config_global_set_root_path(&config, root) != IOX2_OK
        || iox2_config_global_set_prefix(&config, "robodiag_") != IOX2_OK) {
        fprintf(stderr, "listen_verdicts: cannot make the iceoryx2 config for %s\n", root);
        return 1;
    }
    iox2_node_builder_h builder = iox2_node_builder_new(NULL);
    iox2_node_builder_set_config(&builder, &config);
    iox2_node_h node = NULL;
    if (iox2_node_builder_create(builder, NULL, iox2_service_type_e_IPC, &node) != IOX2_OK) {
        fprintf(stderr, "listen_verdicts: cannot create an iceoryx2 node in %s\n", root);
        goto drop_config;
    }

    char name[512];
    snprintf(name, sizeof name, "%s%s", prefix, ROBODIAG_SERVICE_VERDICTS);
    iox2_service_name_h service_name = NULL;
    if (iox2_service_name_new(NULL, name, strlen(name), &service_name) != IOX2_OK) {
        fprintf(stderr, "listen_verdicts: bad service name %s\n", name);
        goto drop_node;
    }
    iox2_service_builder_h sb = iox2_node_service_builder(&node, NULL, iox2_cast_service_name_ptr(service_name));
    iox2_service_builder_pub_sub_h psb = iox2_service_builder_pub_sub(sb);
    const char* type_name = ROBODIAG_VERDICT_TYPE_NAME;
    if (iox2_service_builder_pub_sub_set_payload_type_details(&psb, iox2_type_variant_e_FIXED_SIZE, type_name,
                                                              strlen(type_name), sizeof(robodiag_verdict),
                                                              alignof(robodiag_verdict))
        != IOX2_OK) {
        fprintf(stderr, "listen_verdicts: cannot set the payload type\n");
        goto drop_name;
    }
    iox2_port_factory_pub_sub_h service = NULL;
    /* Open only: the daemon creates the service (with its buffer and port limits). */
    int e = iox2_service_builder_pub_sub_open(psb, NULL, &service);
    if (e != IOX2_OK) {
        fprintf(stderr, "listen_verdicts: cannot open %s in %s: %s (is the daemon running?)\n", name, root,
                iox2_pub_sub_open_or_create_error_string((iox2_pub_sub_open_or_create_error_e) e));
        goto drop_name;
    }
    iox2_port_factory_subscriber_builder_h subb = iox2_port_factory_pub_sub_subscriber_builder(&service, NULL);
    iox2_subscriber_h subscriber = NULL;
    if (iox2_port_factory_subscriber_builder_create(subb, NULL, &subscriber) != IOX2_OK) {
        fprintf(stderr, "listen_verdicts: cannot create a subscriber\n");
        goto drop_service;
    }
    fprintf(stderr, "listen_verdicts: listening on %s\n", name);
    fflush(stderr);

    long got = 0;
    int idle_ms = 0;
    rc = 0;
    while (count < 0 || got < count) {
        iox2_sample_h sample = NULL;
        if (iox2_subscriber_receive(&subscriber, NULL, &sample) != IOX2_OK) {
            fprintf(stderr, "listen_verdicts: receive failed\n");
            rc = 1;
            break;
        }
        if (sample == NULL) {
            if (idle_ms >= 60000) {
                fprintf(stderr, "listen_verdicts: no verdict for 60 s\n");
                rc = count < 0 ? 0 : 2;
                break;
            }
            if (iox2_node_wait(&node, 0, 10 * 1000 * 1000) != IOX2_OK) {
                break; /* a termination signal */
            }
            idle_ms += 10;
            continue;
        }
        idle_ms = 0;
        const robodiag_verdict* v = NULL;
        iox2_sample_payload(&sample, (const void**) &v, NULL);
        if (v->version != ROBODIAG_WIRE_VERSION) {
            fprintf(stderr, "listen_verdicts: verdict of wire version %u, this program reads %d\n",
                    (unsigned) v->version, ROBODIAG_WIRE_VERSION);
            iox2_sample_drop(sample);
            rc = 1;
            break;
        }
        char sensor[ROBODIAG_NAME_LEN + 1];
        char cls[ROBODIAG_CLASS_NAME_LEN + 1] = "undecided";
        name_of(v->sensor, ROBODIAG_NAME_LEN, sensor);
        if (v->class_id >= 0 && v->class_id < v->n_classes && v->class_id < ROBODIAG_MAX_CLASSES) {
            name_of(v->class_names[v->class_id], ROBODIAG_CLASS_NAME_LEN, cls);
        }
        printf("%s %llu %s %.17g %s\n", sensor, (unsigned long long) v->window, cls, v->belief,
               v->alarm <= ROBODIAG_ALARM_STALE ? levels[v->alarm] : "?");
        fflush(stdout);
        iox2_sample_drop(sample);
        got++;
    }

    iox2_subscriber_drop(subscriber);
drop_service:
    iox2_port_factory_pub_sub_drop(service);
drop_name:
    iox2_service_name_drop(service_name);
drop_node:
    iox2_node_drop(node);
drop_config:
    iox2_config_drop(config);
    return rc;
}
