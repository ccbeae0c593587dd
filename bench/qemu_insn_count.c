/* Guest instructions counted by qemu-user, between markers the guest sets: callgrind's
 * --toggle-collect and CALLGRIND_DUMP_STATS_AT for a guest that valgrind cannot run.
 *
 * The guest marks with a system call no kernel has (SAV_INSN_SYSCALL; qemu answers it
 * with ENOSYS and does nothing else): a1 = 1 turns counting on for the calling thread,
 * 2 turns it off, 3 writes "dump <a2> <instructions>" (the sum over all threads since the
 * last dump) to the file given as out=PATH, and starts the next sum from zero.
 *
 * Counted: every guest instruction of a translation block entered while its thread
 * counts (user space only, as callgrind's Ir). A block is counted whole on entry, so a
 * marker's own few instructions around the system call are counted on one side; the
 * caller calibrates its wrapper with an empty one, as with callgrind.
 *
 * Build (qemu-plugin.h of the same qemu version; Debian ships it only in qemu's source
 * package, include/qemu/qemu-plugin.h):
 *   cc -O2 -shared -fPIC -I<dir of qemu-plugin.h> -o libsavinsn.so bench/qemu_insn_count.c
 * Use:  qemu-aarch64 -plugin ./libsavinsn.so,out=counts.txt PROGRAM ...
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <qemu-plugin.h>

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

#define SAV_INSN_SYSCALL 0x5a0f
#define MAX_VCPUS 1024

static uint64_t counted[MAX_VCPUS];
static int counting[MAX_VCPUS];
static FILE *out;

static void tb_exec(unsigned int vcpu, void *n_insns)
{
    if (vcpu < MAX_VCPUS && counting[vcpu]) {
        counted[vcpu] += (uintptr_t)n_insns;
    }
}

static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    uintptr_t n = qemu_plugin_tb_n_insns(tb);
    qemu_plugin_register_vcpu_tb_exec_cb(tb, tb_exec, QEMU_PLUGIN_CB_NO_REGS, (void *)n);
}

static void on_syscall(qemu_plugin_id_t id, unsigned int vcpu, int64_t num, uint64_t a1,
                       uint64_t a2, uint64_t a3, uint64_t a4, uint64_t a5, uint64_t a6,
                       uint64_t a7, uint64_t a8)
{
    if (num != SAV_INSN_SYSCALL || vcpu >= MAX_VCPUS) {
        return;
    }
    if (a1 == 1 || a1 == 2) {
        counting[vcpu] = a1 == 1;
    } else if (a1 == 3) {
        uint64_t sum = 0;
        for (int i = 0; i < MAX_VCPUS; i++) {
            sum += counted[i];
            counted[i] = 0;
        }
        fprintf(out, "dump %llu %llu\n", (unsigned long long)a2, (unsigned long long)sum);
        fflush(out);
    }
}

static void at_exit(qemu_plugin_id_t id, void *unused)
{
    fclose(out);
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    const char *path = NULL;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "out=", 4) == 0) {
            path = argv[i] + 4;
        }
    }
    if (path == NULL || (out = fopen(path, "w")) == NULL) {
        fprintf(stderr, "qemu_insn_count: needs out=PATH, a file it can write\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_vcpu_syscall_cb(id, on_syscall);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
